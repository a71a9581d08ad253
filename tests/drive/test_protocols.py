"""Protocols of ``drive compare``: time-block folds never train on a test row's neighbours,
the random-frames split hides its labels, and every baseline is scored on the scored rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from roadsight.drive.evaluate import score
from roadsight.drive.protocols import (
    concat_logs,
    fold_splits,
    random_frame_split,
    recording_splits,
    take_rows,
)
from roadsight.formats.udacity import DrivingLog


def make_log(times: np.ndarray, steering: np.ndarray | None = None) -> DrivingLog:
    """A log with the given row times (seconds) and no images (protocols never read them)."""
    n = len(times)
    names = tuple(f"IMG/center_{i}.jpg" for i in range(n))
    rng = np.random.default_rng(1)
    return DrivingLog(
        path=Path("/x/driving_log.csv"), center=names, left=names, right=names,
        steering=rng.choice([0.0, 0.0, 0.0, -0.25, 0.5], n) if steering is None else steering,
        throttle=np.full(n, 0.5), brake=np.zeros(n), speed=np.full(n, 20.0),
        timestamp=np.asarray(times, dtype=np.float64), recording=np.zeros(n, dtype=np.int64),
        line=np.arange(1, n + 1))


@pytest.mark.parametrize("folds", [2, 3, 5])
def test_folds_never_train_on_a_test_rows_neighbours(folds: int) -> None:
    # Irregular frame times (a slow stretch, 0.3 s per frame) so rows and seconds differ.
    dt = np.where((np.arange(400) > 150) & (np.arange(400) < 220), 0.3, 0.1)
    times = 1.6e9 + np.cumsum(dt)
    log = make_log(times)
    splits = fold_splits(log, folds, gap_s=1.0)
    assert len(splits) == folds
    tested = np.concatenate([s.test.timestamp for s in splits])
    np.testing.assert_array_equal(tested, times)  # every row held out exactly once
    for split in splits:
        test_t, train_t = split.test.timestamp, split.train.timestamp
        gaps = np.abs(train_t[:, None] - test_t[None, :]).min(axis=1)
        assert gaps.min() > 1.0  # no training row within 1 s of any test row
        # ... and nothing further away was thrown out.
        rest = np.setdiff1d(times, test_t)
        far = rest[np.abs(rest[:, None] - test_t[None, :]).min(axis=1) > 1.0]
        np.testing.assert_array_equal(np.sort(train_t), far)
        # The two sides of the hole are separate recordings: no window spans it.
        for rows in split.train.recordings():
            assert np.all(np.diff(split.train.timestamp[rows]) < 0.5)


def test_folds_gap_is_in_seconds_not_rows() -> None:
    times = 1.6e9 + np.arange(100) * 0.5  # 2 frames per second: 1 s = 2 rows
    split = fold_splits(make_log(times), 2)[0]  # test rows 0..49
    assert split.train.timestamp.min() == pytest.approx(times[52])  # 51 is exactly 1 s away


def test_take_rows_starts_a_recording_at_each_hole() -> None:
    log = make_log(1.6e9 + np.arange(10) * 0.1)
    part = take_rows(log, np.array([0, 1, 2, 5, 6, 9]))
    assert [(r.start, r.stop) for r in part.recordings()] == [(0, 3), (3, 5), (5, 6)]
    assert part.center == tuple(log.center[i] for i in (0, 1, 2, 5, 6, 9))


def test_random_frames_hides_the_held_out_labels_and_scores_only_them() -> None:
    log = make_log(1.6e9 + np.arange(200) * 0.1)
    split = random_frame_split(log, 0.2, seed=4)
    held = split.test_rows
    assert held.sum() == 40 and split.scored == 40
    assert np.all(np.isnan(split.train.steering[held]))
    np.testing.assert_array_equal(split.train.steering[~held], log.steering[~held])
    assert len(split.test) == len(log)  # evaluation plays the whole log in order


def test_recording_splits_give_one_split_per_test_recording() -> None:
    a = make_log(1.6e9 + np.arange(50) * 0.1)
    b = make_log(1.7e9 + np.arange(30) * 0.1)
    test = make_log(np.concatenate([1.8e9 + np.arange(20) * 0.1, 1.9e9 + np.arange(25) * 0.1]))
    test = DrivingLog(**{**test.__dict__, "recording": np.repeat([0, 1], [20, 25])})
    splits = recording_splits([a, b], [test])
    assert [len(s.test) for s in splits] == [20, 25]
    joined = concat_logs([a, b])
    assert len(splits[0].train) == 80 and joined.n_recordings == 2


def test_baselines_are_scored_on_exactly_the_scored_rows() -> None:
    steering = np.array([0.0, 0.0, 0.5, -0.5, 0.0, 1.0, 0.0, -1.0])
    log = make_log(1.6e9 + np.arange(8) * 0.1, steering)
    rows = np.array([True, False, True, True, False, False, True, False])
    predicted = np.zeros((8, 2))
    predicted[:, 0] = 0.1
    result = score(predicted, log, rows, train_median=-0.25)
    truth = steering[rows]
    assert result.frames == 4
    assert result.steering.mae == pytest.approx(np.abs(0.1 - truth).mean())
    assert result.zero.mae == pytest.approx(np.abs(truth).mean())
    assert result.median.mae == pytest.approx(np.abs(-0.25 - truth).mean())
    assert result.ratio == pytest.approx(result.steering.mae / result.zero.mae)
    # Labels of rows that are not scored change no number but the smoothed ones.
    other = steering.copy()
    other[~rows] = 9.0
    again = score(predicted, make_log(log.timestamp, other), rows, train_median=-0.25)
    for name in ("steering", "zero", "median"):
        assert getattr(again, name) == getattr(result, name)


def test_smoothed_column_averages_over_half_a_second() -> None:
    steering = np.zeros(21)
    steering[10] = 1.0  # one key press
    log = make_log(1.6e9 + np.arange(21) * 0.1, steering)
    result = score(np.zeros((21, 2)), log)
    # +-0.25 s holds 5 frames at 10 fps: the spike spreads over 5 rows of 0.2.
    assert result.zero_smoothed.mae == pytest.approx(5 * 0.2 / 21)
    assert result.zero.mae == pytest.approx(1 / 21)


def test_folds_read_the_times_from_udacity_file_names(tmp_path: Path, write_bar_log) -> None:
    from roadsight.formats.udacity import read_driving_log

    log = read_driving_log(write_bar_log(tmp_path, 60))  # names 0.1 s apart
    assert np.all(np.isfinite(log.timestamp))
    for split in fold_splits(log, 3, gap_s=1.0):
        gaps = np.abs(split.train.timestamp[:, None] - split.test.timestamp[None, :])
        assert gaps.min() > 1.0
        assert len(split.train) == 60 - 20 - 10 * (2 if split.name == "fold 2/3" else 1)
