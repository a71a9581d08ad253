"""Domain randomisation: seeded (same seed, same bytes), level 0 untouched, labels kept true."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from roadsight.core.errors import RoadsightError
from roadsight.synth.camera import Camera
from roadsight.synth.object_set import object_frame, write_object_set

SMALL = Camera.kitti(414, 125)


def digest(root) -> str:
    """One hash over every image, label and calib file of a written root."""
    h = hashlib.sha256()
    for path in sorted((root / "training").rglob("*.*")):
        h.update(path.name.encode() + path.read_bytes())
    return h.hexdigest()


@pytest.mark.parametrize("level", [1, 2, 3])
def test_same_seed_same_bytes(tmp_path, level) -> None:
    one = write_object_set(tmp_path / "one", 3, 5, SMALL, randomize=level)
    two = write_object_set(tmp_path / "two", 3, 5, SMALL, workers=2, randomize=level)
    assert digest(one.root) == digest(two.root)
    other = write_object_set(tmp_path / "other", 3, 6, SMALL, randomize=level)
    assert digest(other.root) != digest(one.root)


def test_level_zero_is_the_plain_frame_and_levels_differ() -> None:
    plain = object_frame(3, 1, SMALL)
    assert np.array_equal(object_frame(3, 1, SMALL, randomize=0).image, plain.image)
    images = [object_frame(3, 1, SMALL, randomize=level).image for level in (1, 2, 3)]
    for image in images:
        assert image.shape == plain.image.shape and image.dtype == np.uint8
        assert np.abs(image.astype(int) - plain.image).mean() > 2
    assert not np.array_equal(images[0], images[1])


def test_sensor_level_keeps_the_labels_and_camera() -> None:
    plain, sensor = object_frame(3, 2, SMALL), object_frame(3, 2, SMALL, randomize=1)
    assert np.array_equal(plain.labels.bbox, sensor.labels.bbox)
    assert sensor.camera == SMALL


def test_scene_level_moves_the_camera_and_its_calib_follows(tmp_path) -> None:
    from roadsight.formats.kitti_object import KittiObjectRoot, read_calib

    frame = object_frame(3, 2, SMALL, randomize=2)
    assert frame.camera != SMALL
    assert 1.3 <= frame.camera.mount_height <= 2.0
    root = KittiObjectRoot(write_object_set(tmp_path / "r", 3, 3, SMALL, randomize=2).root)
    calib = read_calib(root.calib_path("000002"))
    assert calib.P2[1, 2] == pytest.approx(frame.camera.cy, abs=1e-6)


def test_clutter_never_covers_a_labelled_box() -> None:
    """Level 3 differs from level 2 only by clutter: inside every box the pixels match."""
    from dataclasses import replace

    import roadsight.synth.randomize as randomize

    frame = object_frame(4, 0, SMALL, randomize=3)
    rng = np.random.default_rng(0)
    image = frame.image.copy()
    before = image.copy()
    randomize._distractors(image, replace(frame.labels), rng)
    for x1, y1, x2, y2 in frame.labels.bbox.astype(int):
        assert np.array_equal(image[y1:y2 + 1, x1:x2 + 1], before[y1:y2 + 1, x1:x2 + 1])


def test_level_out_of_range_is_refused(tmp_path) -> None:
    with pytest.raises(RoadsightError, match=r"--randomize must be 0\.\.3"):
        write_object_set(tmp_path / "bad", 1, 0, SMALL, randomize=4)
