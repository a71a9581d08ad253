"""Steering sequences: windows stay inside recordings; one augmentation per sequence."""

from __future__ import annotations

import colorsys
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from roadsight.core.errors import RoadsightError
from roadsight.datasets.steering import (
    AugmentConfig,
    SequenceAugmentation,
    SequenceConfig,
    SteeringSequences,
    draw_augmentation,
    prepare_frame,
    scale_value,
    sequence_starts,
    shift_frames,
    time_split,
)
from roadsight.formats.udacity import (
    DrivingLogRow,
    read_driving_log,
    udacity_image_name,
    write_driving_log,
)

CAMERA_LEVEL = {"center": 100, "left": 50, "right": 150}


def write_log(folder: Path, lengths: list[int], size: tuple[int, int] = (16, 32)) -> Path:
    """Recordings of ``lengths`` frames, 10 minutes apart. Each image: the camera's grey level
    in the green channel, the row index in red, and a white marker in the left quarter."""
    (folder / "IMG").mkdir(parents=True)
    rows, index = [], 0
    start = datetime(2020, 1, 1, 12, 0, 0)
    for rec, length in enumerate(lengths):
        for i in range(length):
            when = start + timedelta(minutes=10 * rec, seconds=0.1 * i)
            names = []
            for cam in ("center", "left", "right"):
                pixels = np.zeros((*size, 3), dtype=np.uint8)
                pixels[..., 0] = index % 256
                pixels[..., 1] = CAMERA_LEVEL[cam]
                pixels[:, : size[1] // 4, 2] = 255
                name = udacity_image_name(cam, when)
                Image.fromarray(pixels).save(folder / "IMG" / name.replace(".jpg", ".png"))
                names.append("IMG/" + name.replace(".jpg", ".png"))
            rows.append(DrivingLogRow(*names, steering=round(0.01 * (index % 50), 2),
                                      throttle=0.5, brake=0.0, speed=20.0))
            index += 1
    write_driving_log(folder / "driving_log.csv", rows)
    return folder / "driving_log.csv"


@pytest.fixture(scope="module")
def small_log(tmp_path_factory: pytest.TempPathFactory):
    return read_driving_log(write_log(tmp_path_factory.mktemp("log"), [12, 5, 30]))


def test_fixture_has_three_recordings(small_log) -> None:
    assert small_log.recordings() == [slice(0, 12), slice(12, 17), slice(17, 47)]


def test_sampler_never_crosses_a_recording_boundary(small_log) -> None:
    starts = sequence_starts(small_log, 10)
    assert set(starts.tolist()) == set(range(0, 3)) | set(range(17, 38))
    data = SteeringSequences(small_log, SequenceConfig(frame_size=(16, 32)), seed=3)
    for step in range(200):
        first, _ = data.draw(step)
        for s in first:
            assert len(set(small_log.recording[s:s + 10].tolist())) == 1
            assert s + 10 <= len(small_log)


def test_too_short_recordings_are_refused(small_log) -> None:
    with pytest.raises(RoadsightError, match="no recording has 31 consecutive"):
        SteeringSequences(small_log, SequenceConfig(frames=31), seed=0)


def test_batches_are_a_pure_function_of_seed_and_step(small_log) -> None:
    config = SequenceConfig(frame_size=(16, 32), augment=AugmentConfig(
        brightness=(0.5, 1.5), shift_x_px=40, shift_y_px=20))
    a = SteeringSequences(small_log, config, seed=7)
    b = SteeringSequences(small_log, config, seed=7)
    b.batch_at(99)  # history must not matter
    for key in ("frames", "steering", "start"):
        np.testing.assert_array_equal(a.batch_at(5)[key], b.batch_at(5)[key])
    assert not np.array_equal(a.batch_at(5)["start"], a.batch_at(6)["start"]) or \
        not np.array_equal(a.batch_at(5)["frames"], a.batch_at(6)["frames"])
    other = SteeringSequences(small_log, config, seed=8)
    assert not np.array_equal(a.batch_at(5)["frames"], other.batch_at(5)["frames"])


def test_one_augmentation_for_every_frame_of_a_sequence(small_log) -> None:
    config = SequenceConfig(frame_size=(16, 32), augment=AugmentConfig(side_cameras=0.7,
                                                                        flip=0.5))
    data = SteeringSequences(small_log, config, seed=1)
    seen = set()
    for step in range(30):
        batch = data.batch_at(step)
        _, augs = data.draw(step)
        for seq, aug in enumerate(augs):
            frames = batch["frames"][seq].astype(int)
            marker_left = frames[:, :, :8, 2].mean(axis=(1, 2)) > 200
            marker_right = frames[:, :, -8:, 2].mean(axis=(1, 2)) > 200
            assert marker_left.all() != aug.flip and marker_right.all() == aug.flip
            green = np.abs(frames[..., 1] - CAMERA_LEVEL[aug.camera]).max()
            assert green <= 2  # every frame from the same camera
            start = batch["start"][seq]
            gt = small_log.steering[start:start + 10]
            offset = {"center": 0, "left": 0.25, "right": -0.25}[aug.camera]
            expected = -(gt + offset) if aug.flip else gt + offset
            np.testing.assert_allclose(batch["steering"][seq], expected)
            seen.add((aug.camera, aug.flip))
    assert len(seen) == 6  # every camera with and without flip was exercised


def test_steering_sign_rules() -> None:
    config = AugmentConfig(side_offset=0.2, steer_per_px=0.01)
    gt = np.array([0.1, -0.3])
    assert SequenceAugmentation("left").steering(gt, config).tolist() == pytest.approx([0.3, -0.1])
    assert SequenceAugmentation("right").steering(gt, config).tolist() == \
        pytest.approx([-0.1, -0.5])
    assert SequenceAugmentation(flip=True).steering(gt, config).tolist() == \
        pytest.approx([-0.1, 0.3])
    # Content moved right by 10 source px: the car is left of the lane -> steer right (+0.1).
    assert SequenceAugmentation(shift_x=10).steering(gt, config).tolist() == \
        pytest.approx([0.2, -0.2])
    assert SequenceAugmentation(shift_y=30).steering(gt, config).tolist() == \
        pytest.approx(gt.tolist())


def test_horizontal_shift_moves_content_right_in_frame_pixels() -> None:
    frames = np.zeros((2, 4, 16, 3), dtype=np.uint8)
    frames[:, :, 3] = 255
    config = AugmentConfig(source_width=32)  # 16-px frames: 1 frame px = 2 source px
    out = SequenceAugmentation(shift_x=4).frames(frames, config)
    assert np.flatnonzero(out[0, 0, :, 0]).tolist() == [5]
    down = shift_frames(frames[:, :, :, :1] + np.arange(4, dtype=np.uint8)[None, :, None, None],
                        0, 1)
    assert down[0, :, 0, 0].tolist() == [0, 0, 1, 2]  # edge row repeated


def test_brightness_scales_hsv_value_and_keeps_hue_and_saturation() -> None:
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 200, (1, 5, 5, 3), dtype=np.uint8)
    out = scale_value(frames, 1.2)
    for before, after in zip(frames.reshape(-1, 3) / 255, out.reshape(-1, 3) / 255, strict=True):
        h0, s0, v0 = colorsys.rgb_to_hsv(*before)
        h1, s1, v1 = colorsys.rgb_to_hsv(*after)
        assert v1 == pytest.approx(min(v0 * 1.2, 1.0), abs=2 / 255)
        if s0 > 0.1 and v0 > 0.1:
            assert h1 == pytest.approx(h0, abs=0.02) and s1 == pytest.approx(s0, abs=0.03)


def test_draw_without_side_cameras_stays_on_centre() -> None:
    rng = np.random.default_rng(0)
    cams = {draw_augmentation(rng, AugmentConfig(side_cameras=1.0), side_cameras=False).camera
            for _ in range(50)}
    assert cams == {"center"}


def test_time_split_is_contiguous_and_time_ordered(small_log) -> None:
    train, val, test = time_split(small_log, val=0.1, test=0.2)
    assert len(train) + len(val) + len(test) == len(small_log)
    assert train.line[-1] < val.line[0] < val.line[-1] < test.line[0]
    assert test.recordings()[0].start == 0 and test.recording[0] == 0
    with pytest.raises(RoadsightError):
        time_split(small_log, val=0.5, test=0.5)


def test_prepare_frame_resizes_to_height_width() -> None:
    frame = np.zeros((160, 320, 3), dtype=np.uint8)
    assert prepare_frame(frame, (40, 80)).shape == (40, 80, 3)
    small = np.arange(40 * 80 * 3, dtype=np.uint8).reshape(40, 80, 3)
    np.testing.assert_array_equal(prepare_frame(small, (40, 80)), small)


@pytest.mark.parametrize("shape,size", [((160, 320), (40, 80)), ((96, 96), (40, 80)),
                                        ((375, 1242), (66, 200)), ((40, 80), (66, 200))])
def test_prepare_frame_stays_within_one_grey_level_of_pillows_bilinear(shape, size) -> None:
    """The training frames and the live frames share this resize; it replaced Pillow's
    BILINEAR (what the recipe's numbers were measured with), so it must look the same."""
    from PIL import Image

    rng = np.random.default_rng(1)
    smooth = np.cumsum(rng.normal(0, 8, (*shape, 3)), axis=1) % 256
    for frame in (rng.integers(0, 256, (*shape, 3)), smooth):
        frame = frame.astype(np.uint8)
        pillow = np.asarray(Image.fromarray(frame).resize(size[::-1], Image.Resampling.BILINEAR))
        ours = prepare_frame(frame, size)
        assert ours.shape == (*size, 3) and ours.dtype == np.uint8
        difference = np.abs(ours.astype(int) - pillow.astype(int))
        assert difference.max() <= 1 and difference.mean() < 0.3


def test_prepare_frame_takes_a_read_only_frame_without_a_warning(recwarn) -> None:
    frame = np.zeros((160, 320, 3), dtype=np.uint8)
    frame.flags.writeable = False  # np.asarray(PIL image) is read-only
    assert prepare_frame(frame, (40, 80)).shape == (40, 80, 3)
    assert not [w for w in recwarn if "not writable" in str(w.message)]
