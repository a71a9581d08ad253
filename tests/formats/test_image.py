"""The shared image decoder: unusual pixel formats become the right 8-bit RGB or a
FormatError naming the source — for KITTI frames and Udacity frames alike."""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from roadsight.core.errors import FormatError
from roadsight.formats.image import decode_rgb
from roadsight.formats.kitti_object import read_image
from roadsight.formats.udacity import decode_jpeg, read_camera_image


def _saved(image: Image.Image, fmt: str) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format=fmt)
    return buffer.getvalue()


def test_sixteen_bit_grey_is_scaled_not_clipped_by_both_readers(tmp_path: Path) -> None:
    eight = np.arange(256, dtype=np.uint8).reshape(16, 16)
    # 8-bit values written as 16-bit (v * 257, as image tools do) must read back exactly.
    path = tmp_path / "deep.png"
    path.write_bytes(_saved(Image.fromarray(eight.astype(np.uint16) * 257), "PNG"))
    for reader in (read_image, read_camera_image):
        got = reader(path)
        assert got.dtype == np.uint8 and got.shape == (16, 16, 3)
        assert np.array_equal(got, np.repeat(eight[..., None], 3, axis=2))


def test_big_endian_sixteen_bit_grey_is_scaled_too() -> None:
    values = np.array([[0, 256, 65535]], dtype=">u2")
    image = Image.frombytes("I;16B", (3, 1), values.tobytes())
    assert decode_rgb(io.BytesIO(_saved(image, "TIFF")), "frame.tif")[0, :, 0].tolist() == [
        0, 1, 255]


def test_pixels_without_a_known_range_are_refused_naming_the_source() -> None:
    image = Image.fromarray(np.array([[0.5, 2.0]], dtype=np.float32), mode="F")
    with pytest.raises(FormatError, match=r"^frame\.tif: pixel mode 'F'"):
        decode_rgb(io.BytesIO(_saved(image, "TIFF")), "frame.tif")


def test_a_decompression_bomb_in_telemetry_bytes_is_a_format_error() -> None:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))

    bomb = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 20000, 20000, 8, 2,
                                                              0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + chunk(b"IEND", b""))
    with pytest.raises(FormatError, match=r"^telemetry image: not a readable image"):
        decode_jpeg(bomb, "telemetry image")
