"""Train/test protocols for steering logs: time-block folds, other recordings, random frames.

Neighbouring frames of a recording are near-duplicates (10 per second), so where the test
rows come from decides what a score means:

- ``folds``: K contiguous time blocks of one log, each held out once. Training rows within
  ``gap_s`` seconds (by the file-name timestamps) of any held-out row are dropped, so no
  training frame is a near-copy of a test frame. What is left of the log on each side of the
  gap becomes its own recording (a training window never jumps over the hole).
- ``recordings``: train on some logs, test on others (``--data A --data B --test C``); one
  result row per test recording.
- ``random-frames``: a seeded random share of frames held out, as a random split does. The
  held-out frames stay in the training windows as *inputs* (a sequence model needs
  consecutive frames) but their labels are hidden (NaN, masked out of the loss); evaluation
  plays the whole log and scores only those frames. Their neighbours 0.1 s away are trained
  on: this is the leaky protocol, kept to show how much it flatters a score.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roadsight.core.errors import RoadsightError
from roadsight.datasets.steering import row_times
from roadsight.drive.config import DriveConfig
from roadsight.formats.udacity import DrivingLog, read_steering_log

PROTOCOLS = ("time-block", "folds", "recordings", "random-frames")


@dataclass(frozen=True, eq=False)
class Split:
    """One train/test pair. ``test_rows`` marks the scored rows of ``test`` (None: all);
    ``val`` (optional) picks best.pt."""

    name: str
    train: DrivingLog
    test: DrivingLog
    test_rows: np.ndarray | None = None
    val: DrivingLog | None = None

    @property
    def scored(self) -> int:
        return len(self.test) if self.test_rows is None else int(self.test_rows.sum())


def take_rows(log: DrivingLog, index: np.ndarray) -> DrivingLog:
    """The rows ``index`` (increasing) of ``log``; a hole in ``index`` starts a new recording."""
    index = np.asarray(index, dtype=np.int64)
    if len(index) and np.any(np.diff(index) <= 0):
        raise ValueError("take_rows needs strictly increasing row numbers")
    starts = np.zeros(len(index), dtype=bool)
    if len(index):
        starts[1:] = (np.diff(index) != 1) | (np.diff(log.recording[index]) != 0)

    def pick(column: tuple[str, ...] | None) -> tuple[str, ...] | None:
        return None if column is None else tuple(column[i] for i in index)

    return dataclasses.replace(
        log, center=pick(log.center), left=pick(log.left), right=pick(log.right),
        steering=log.steering[index], throttle=log.throttle[index], brake=log.brake[index],
        speed=log.speed[index], timestamp=log.timestamp[index],
        recording=np.cumsum(starts).astype(np.int64), line=log.line[index])


def concat_logs(logs: Sequence[DrivingLog]) -> DrivingLog:
    """Several logs as one (each keeps its own recordings); named after the first."""
    if not logs:
        raise RoadsightError("no training logs")
    first = logs[0]
    if any(log.steering_unit != first.steering_unit for log in logs):
        raise RoadsightError("cannot train on simulator and real-road logs together: their "
                             "steering units differ")
    offsets = np.cumsum([0] + [log.n_recordings for log in logs[:-1]])
    sides = all(log.left is not None for log in logs)

    def join(name: str) -> tuple[str, ...] | None:
        if name != "center" and not sides:
            return None
        return tuple(p for log in logs for p in getattr(log, name))

    arrays = {name: np.concatenate([getattr(log, name) for log in logs])
              for name in ("steering", "throttle", "brake", "speed", "timestamp", "line")}
    return dataclasses.replace(
        first, center=join("center"), left=join("left"), right=join("right"), **arrays,
        recording=np.concatenate([log.recording + o for log, o in zip(logs, offsets,
                                                                      strict=True)]),
        has_throttle=all(log.has_throttle for log in logs),
        skipped=sum(log.skipped for log in logs))


def fold_splits(log: DrivingLog, folds: int, gap_s: float = 1.0) -> list[Split]:
    """K contiguous blocks, each held out once; training rows within ``gap_s`` seconds of a
    held-out row are removed (see the module docstring)."""
    if folds < 2:
        raise RoadsightError(f"--folds {folds}: need at least 2 blocks")
    if len(log) < folds * 10:
        raise RoadsightError(f"{log.path}: {len(log)} rows are too few for {folds} folds")
    times = row_times(log)
    edges = np.linspace(0, len(log), folds + 1).round().astype(int)
    splits = []
    for k in range(folds):
        a, b = edges[k], edges[k + 1]
        test_times = np.sort(times[a:b])
        # Distance of every row to its nearest held-out row, in seconds.
        pos = np.searchsorted(test_times, times)
        before = test_times[np.clip(pos - 1, 0, len(test_times) - 1)]
        after = test_times[np.clip(pos, 0, len(test_times) - 1)]
        distance = np.minimum(np.abs(times - before), np.abs(times - after))
        keep = distance > gap_s
        keep[a:b] = False
        splits.append(Split(f"fold {k + 1}/{folds}", take_rows(log, np.flatnonzero(keep)),
                            log[a:b]))
    return splits


def random_frame_split(log: DrivingLog, share: float, seed: int) -> Split:
    """The leaky random split: ``share`` of the frames held out (labels hidden in training)."""
    if not 0 < share < 1:
        raise RoadsightError(f"random-frames needs a test share in (0, 1), not {share}")
    rng = np.random.default_rng(seed)
    held = np.zeros(len(log), dtype=bool)
    held[rng.choice(len(log), size=max(1, round(len(log) * share)), replace=False)] = True
    steering = log.steering.copy()
    steering[held] = np.nan
    return Split(f"random {share:.0%} of frames", dataclasses.replace(log, steering=steering),
                 log, held)


def recording_splits(train: Sequence[DrivingLog], tests: Sequence[DrivingLog]) -> list[Split]:
    """Train on all of ``train``; one split per test recording of ``tests`` (same model)."""
    joined = concat_logs(train)
    splits = []
    for log in tests:
        for r, rows in enumerate(log.recordings()):
            suffix = f" #{r + 1}" if log.n_recordings > 1 else ""
            splits.append(Split(f"{log.path.parent.name}/{log.path.name}{suffix}", joined,
                                log[rows]))
    return splits


def splits_for(config: DriveConfig, data: Sequence[str], test_logs: Sequence[str],
               protocol: str | None, folds: int | None, gap_s: float = 1.0
               ) -> list[Split] | None:
    """The splits ``drive compare`` options ask for (None: the time-block default, which
    ``compare`` makes from ``config``). The protocol follows from the options where not named."""
    if protocol is None:
        protocol = "folds" if folds else "recordings" if test_logs else "time-block"
    if protocol not in PROTOCOLS:
        raise RoadsightError(f"--protocol {protocol}: choose one of {', '.join(PROTOCOLS)}")
    if folds and protocol != "folds":
        raise RoadsightError(f"--folds is its own protocol, not {protocol}")
    if test_logs and protocol != "recordings":
        raise RoadsightError(f"--test LOG is the recordings protocol, not {protocol}")
    if not data:
        raise RoadsightError("no data: pass --data LOG.csv (or a folder holding one)")
    if protocol != "recordings" and len(data) > 1:
        raise RoadsightError(f"{protocol} splits one recording; several --data need "
                             "--test LOG (train on some recordings, test on others)")

    def read(path: str) -> DrivingLog:
        return read_steering_log(path, skip_missing=config.skip_missing)

    if protocol == "time-block":
        return None
    if protocol == "folds":
        if not folds:
            raise RoadsightError("--protocol folds needs --folds K")
        return fold_splits(read(data[0]), folds, gap_s)
    if protocol == "random-frames":
        return [random_frame_split(read(data[0]), config.test, config.seed)]
    if not test_logs:
        raise RoadsightError("--protocol recordings needs --test LOG.csv")
    return recording_splits([read(p) for p in data], [read(p) for p in test_logs])
