"""Bad images in, clean answers out: the two image readers a user's files reach (KITTI
``image_2`` frames and Udacity camera frames) give a FormatError naming the file, or the
image's true pixels as RGB uint8 — never another exception, never silently wrong pixels.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from roadsight.core.errors import FormatError
from roadsight.formats.kitti_object import read_image
from roadsight.formats.udacity import read_camera_image

READERS = [pytest.param(read_image, id="kitti_object.read_image"),
           pytest.param(read_camera_image, id="udacity.read_camera_image")]
Reader = Callable[[Path], np.ndarray]
SIZE = (24, 16)  # width, height: small enough to cut at every byte


def _encoded(image: Image.Image, fmt: str) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format=fmt)
    return buffer.getvalue()


def _noise(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


def _gradient() -> np.ndarray:
    """A smooth RGB image, which JPEG reproduces closely (noise it would not)."""
    x, y = np.meshgrid(np.linspace(0, 255, SIZE[0]), np.linspace(0, 255, SIZE[1]))
    return np.stack([x, y, (x + y) / 2], axis=2).astype(np.uint8)


def _read(reader: Reader, path: Path) -> np.ndarray | FormatError:
    """The pixels, or the FormatError; any other exception escapes (and fails the test)."""
    try:
        pixels = reader(path)
    except FormatError as err:
        assert str(err).startswith(str(path)), str(err)
        return err
    assert pixels.dtype == np.uint8 and pixels.ndim == 3 and pixels.shape[2] == 3
    return pixels


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + kind + data
            + struct.pack(">I", zlib.crc32(kind + data)))


@pytest.mark.parametrize("reader", READERS)
@pytest.mark.parametrize("fmt", ["PNG", "JPEG"])
def test_a_file_cut_at_any_byte_gives_format_error_or_the_whole_image(
        reader: Reader, fmt: str, tmp_path: Path) -> None:
    source = _noise((8, 12, 3)) if fmt == "PNG" else _gradient()
    data = _encoded(Image.fromarray(source), fmt)
    whole_path = tmp_path / f"whole.{fmt.lower()}"
    whole_path.write_bytes(data)
    whole = reader(whole_path)
    if fmt == "PNG":
        assert np.array_equal(whole, source)
    path = tmp_path / f"cut.{fmt.lower()}"
    for cut in range(len(data)):
        path.write_bytes(data[:cut])
        got = _read(reader, path)
        if not isinstance(got, FormatError):
            # Only a cut in the trailer may still decode: JPEG's end marker, or PNG's checksums
            # (zlib's Adler-32 and the chunk CRC, which PIL does not verify) and IEND chunk.
            assert cut >= len(data) - 20, f"cut at byte {cut} of {len(data)} decoded"
            assert np.array_equal(got, whole), f"cut at byte {cut} of {len(data)} decoded wrong"


@pytest.mark.parametrize("reader", READERS)
@pytest.mark.parametrize("mode", ["L", "LA", "P", "RGBA", "1", "RGB"])
def test_other_modes_become_the_same_pixels_in_rgb(reader: Reader, mode: str,
                                                   tmp_path: Path) -> None:
    h, w = SIZE[1], SIZE[0]
    if mode == "L":
        grey = _noise((h, w))
        image, expected = Image.fromarray(grey), np.repeat(grey[..., None], 3, axis=2)
    elif mode == "LA":
        grey_alpha = _noise((h, w, 2))
        image = Image.fromarray(grey_alpha, mode="LA")
        expected = np.repeat(grey_alpha[..., :1], 3, axis=2)
    elif mode == "P":
        index, palette = _noise((h, w)) % 16, _noise((16, 3), seed=1)
        image = Image.fromarray(index, mode="L").convert("P")
        image.putpalette(palette.reshape(-1).tolist())
        expected = palette[index]
    elif mode == "RGBA":
        rgba = _noise((h, w, 4))
        image, expected = Image.fromarray(rgba, mode="RGBA"), rgba[..., :3]  # alpha dropped
    elif mode == "1":
        bits = _noise((h, w)) > 127
        image = Image.fromarray(bits)
        expected = np.repeat(np.where(bits, 255, 0).astype(np.uint8)[..., None], 3, axis=2)
    else:
        expected = _noise((h, w, 3))
        image = Image.fromarray(expected)
    assert image.mode == mode
    path = tmp_path / "frame.png"
    path.write_bytes(_encoded(image, "PNG"))
    got = reader(path)
    assert got.dtype == np.uint8 and got.shape == (h, w, 3)
    assert np.array_equal(got, expected)


@pytest.mark.parametrize("reader", READERS)
def test_sixteen_bit_grey_is_scaled_to_eight_bits_or_refused(reader: Reader,
                                                             tmp_path: Path) -> None:
    deep = np.linspace(0, 65535, SIZE[0] * SIZE[1]).astype(np.uint16).reshape(SIZE[1], SIZE[0])
    path = tmp_path / "deep.png"
    path.write_bytes(_encoded(Image.fromarray(deep), "PNG"))
    assert Image.open(path).mode == "I;16"
    got = _read(reader, path)
    if isinstance(got, FormatError):
        return
    assert np.abs(got[..., 0].astype(float) - deep / 257.0).max() <= 1.0
    assert np.array_equal(got[..., 0], got[..., 1]) and np.array_equal(got[..., 0], got[..., 2])


@pytest.mark.parametrize("reader", READERS)
@pytest.mark.parametrize("what", ["empty file", "text named .png", "folder named .png",
                                  "missing file", "jpeg named .png", "zero-width header"])
def test_files_that_are_not_images_give_format_error(reader: Reader, what: str,
                                                     tmp_path: Path) -> None:
    path = tmp_path / "frame.png"
    if what == "empty file":
        path.write_bytes(b"")
    elif what == "text named .png":
        path.write_text("Car 0.00 0 1.85 387.63 181.54 423.81 203.12\n")
    elif what == "folder named .png":
        path.mkdir()
    elif what == "jpeg named .png":
        # Not an error: the content decides, and it is a good image.
        path.write_bytes(_encoded(Image.fromarray(_gradient()), "JPEG"))
        assert reader(path).shape == (SIZE[1], SIZE[0], 3)
        return
    elif what == "zero-width header":
        header = struct.pack(">IIBBBBB", 0, 5, 8, 2, 0, 0, 0)
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", header)
                         + _png_chunk(b"IEND", b""))
    with pytest.raises(FormatError) as caught:
        reader(path)
    assert str(caught.value).startswith(str(path))


def _decompression_bomb(path: Path) -> None:
    """A valid PNG header claiming 20000 x 20000 pixels with almost no data behind it."""
    header = struct.pack(">IIBBBBB", 20000, 20000, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", header)
                     + _png_chunk(b"IDAT", zlib.compress(b"\x00" * 64))
                     + _png_chunk(b"IEND", b""))


def test_kitti_reader_refuses_a_decompression_bomb(tmp_path: Path) -> None:
    path = tmp_path / "bomb.png"
    _decompression_bomb(path)
    with pytest.raises(FormatError):
        read_image(path)


def test_udacity_reader_refuses_a_decompression_bomb(tmp_path: Path) -> None:
    path = tmp_path / "bomb.png"
    _decompression_bomb(path)
    with pytest.raises(FormatError):
        read_camera_image(path)


@pytest.mark.parametrize("reader", READERS)
@pytest.mark.parametrize("fmt", ["PNG", "JPEG"])
def test_corrupted_bytes_give_format_error_or_an_rgb_image(reader: Reader, fmt: str,
                                                           tmp_path: Path) -> None:
    data = _encoded(Image.fromarray(_gradient()), fmt)
    path = tmp_path / f"frame.{fmt.lower()}"

    @settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(edits=st.lists(st.tuples(st.integers(0, len(data) - 1), st.integers(0, 255)),
                          min_size=1, max_size=4))
    def run(edits: list[tuple[int, int]]) -> None:
        broken = bytearray(data)
        for where, value in edits:
            broken[where] = value
        path.write_bytes(bytes(broken))
        _read(reader, path)

    run()
