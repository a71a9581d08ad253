"""The fast PNG writer of synthetic frames: lossless with either deflate, readable by all."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from roadsight.formats.kitti_object import read_image
from roadsight.synth import png
from roadsight.synth.png import encode_png, write_png


def _images() -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)  # odd sizes, every byte value
    ramp = np.broadcast_to(np.arange(200, dtype=np.uint8)[None, :, None], (5, 200, 3))
    one = np.full((1, 1, 3), 255, np.uint8)
    return [noise, np.ascontiguousarray(ramp), one]


@pytest.mark.parametrize("fast", [True, False], ids=["isal-or-zlib", "zlib"])
def test_encoded_files_decode_to_exactly_the_pixels(monkeypatch, fast):
    if not fast:
        monkeypatch.setattr(png, "isal_zlib", None)
    for image in _images():
        decoded = Image.open(io.BytesIO(encode_png(image)))
        assert decoded.mode == "RGB" and decoded.size == (image.shape[1], image.shape[0])
        assert np.array_equal(np.asarray(decoded), image)


def test_the_filter_makes_smooth_images_small():
    ramp = np.ascontiguousarray(np.broadcast_to(
        np.arange(256, dtype=np.uint8)[None, :, None], (64, 256, 3)))
    assert len(encode_png(ramp)) < ramp.nbytes / 4


def test_written_file_reads_back_through_the_kitti_reader(tmp_path):
    image = _images()[0]
    write_png(tmp_path / "000000.png", image)
    assert np.array_equal(read_image(tmp_path / "000000.png"), image)
    assert [p.name for p in tmp_path.iterdir()] == ["000000.png"]  # no temporary left


def test_bad_arrays_and_names_are_refused(tmp_path):
    with pytest.raises(ValueError, match="uint8"):
        encode_png(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match="uint8"):
        encode_png(np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match="without pixels"):
        encode_png(np.zeros((0, 4, 3), np.uint8))
    with pytest.raises(ValueError, match=r"\.png"):
        write_png(tmp_path / "x.jpg", np.zeros((4, 4, 3), np.uint8))
