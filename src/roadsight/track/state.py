"""What a tracker keeps per track and returns per frame, shared by SORT and our tracker."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

from roadsight.track.kalman import SortMotion, XyahMotion


@dataclass
class TrackTable:
    """Every live track, one row each, as columns (a struct of arrays).

    Why columns: a frame touches all tracks (predict, match, update, age), and one numpy call
    over a column costs what one call per track would cost for a single track; a list of
    per-track objects would have to be stacked into arrays and scattered back every frame.

    ``hit_streak``: consecutive frames with a matched detection up to now;
    ``misses``: consecutive frames without one; ``detection``: index of the detection matched
    in the current frame, -1 if none; ``last_box`` / ``last_frame``: the latest *observation*
    (the detection, not the filter's estimate) — what observation-centric recovery matches
    against; ``snapshot_mean`` / ``snapshot_cov``: the filter state right after it.
    Filter state layout: see ``kalman`` (``mean`` (T, 8), ``cov`` (T, 3, 4)).
    """

    track_id: np.ndarray      # (T,) int64
    cls: np.ndarray           # (T,) the class, in the detections' dtype
    mean: np.ndarray          # (T, 8)
    cov: np.ndarray           # (T, 3, 4)
    score: np.ndarray         # (T,) float64, of the latest matched detection
    detection: np.ndarray     # (T,) int64
    hit_streak: np.ndarray    # (T,) int64
    misses: np.ndarray        # (T,) int64
    confirmed: np.ndarray     # (T,) bool
    last_box: np.ndarray      # (T, 4)
    last_frame: np.ndarray    # (T,) int64
    snapshot_mean: np.ndarray  # (T, 8)
    snapshot_cov: np.ndarray   # (T, 3, 4)

    def __len__(self) -> int:
        return int(self.track_id.shape[0])

    @classmethod
    def empty(cls, dim: int) -> TrackTable:
        return cls.births(np.zeros((0, 4)), np.zeros(0), np.zeros(0, "<U1"), np.zeros((0, dim)),
                          np.zeros((0, 3, 4)), first_id=0, frame=0, detection=np.zeros(0, int),
                          confirmed=False)

    @classmethod
    def births(cls, boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray,
               mean: np.ndarray, cov: np.ndarray, *, first_id: int, frame: int,
               detection: np.ndarray, confirmed: bool, hit_streak: int = 1) -> TrackTable:
        """New tracks for detections ``boxes``, ids counting up from ``first_id``.

        ``hit_streak``: what the birth detection counts for (1 for ours; the reference SORT
        counts only later matches, so it starts its tracks at 0).
        """
        n = len(boxes)
        return cls(
            track_id=np.arange(first_id, first_id + n, dtype=np.int64), cls=classes,
            mean=mean, cov=cov, score=scores.astype(np.float64),
            detection=detection.astype(np.int64),
            hit_streak=np.full(n, hit_streak, np.int64), misses=np.zeros(n, np.int64),
            confirmed=np.full(n, confirmed), last_box=boxes, last_frame=np.full(n, frame),
            snapshot_mean=mean.copy(), snapshot_cov=cov.copy(),
        )

    def select(self, rows: np.ndarray) -> TrackTable:
        """The tracks at ``rows`` (an index or a boolean mask), in that order."""
        return TrackTable(*(getattr(self, f)[rows] for f in _COLUMNS))

    def extend(self, other: TrackTable) -> TrackTable:
        """These tracks followed by ``other``'s."""
        if not len(self):
            return other
        return TrackTable(*(np.concatenate([getattr(self, f), getattr(other, f)])
                            for f in _COLUMNS))


_COLUMNS = tuple(f.name for f in fields(TrackTable))


@dataclass(frozen=True)
class FrameTracks:
    """The tracks a tracker reports for one frame.

    ``boxes`` (K, 4) x1 y1 x2 y2 (the filter's posterior), ``track_id`` (K,) int64 >= 0,
    ``scores`` (K,) the matched detection's score, ``classes`` (K,) the track's class,
    ``detection`` (K,) index of the input detection it was matched to in this frame.
    """

    track_id: np.ndarray
    boxes: np.ndarray
    scores: np.ndarray
    classes: np.ndarray
    detection: np.ndarray

    def __len__(self) -> int:
        return int(self.track_id.shape[0])


class OnlineTracker(Protocol):
    """Frame-by-frame tracker: ``reset()`` at a sequence start, then ``update`` per frame."""

    def reset(self) -> None: ...

    def update(self, boxes: np.ndarray, scores: np.ndarray,
               classes: np.ndarray) -> FrameTracks: ...


class TableTracker:
    """What SORT and our tracker share: the track table, id counter, births and reporting.

    Subclasses set ``motion`` (a ``kalman`` filter) before calling ``reset``.
    """

    motion: SortMotion | XyahMotion

    def reset(self) -> None:
        """Forget every track: the next ``update`` is the first frame of a sequence."""
        self.tracks = TrackTable.empty(self.motion.dim)
        self.frame = -1
        self._next_id = 0

    def _start_tracks(self, boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray,
                      detection: np.ndarray, confirmed: bool, hit_streak: int = 1) -> None:
        """Append one new track per detection (ids in detection order)."""
        if not len(boxes):
            return
        mean, cov = self.motion.initiate(boxes)
        self.tracks = self.tracks.extend(TrackTable.births(
            boxes, scores, classes, mean, cov, first_id=self._next_id, frame=self.frame,
            detection=detection, confirmed=confirmed, hit_streak=hit_streak))
        self._next_id += len(boxes)

    def _report(self, rows: np.ndarray, class_dtype: np.dtype) -> FrameTracks:
        """The tracks at ``rows`` (mask or index) as this frame's output."""
        t = self.tracks
        return FrameTracks(
            track_id=t.track_id[rows], boxes=self.motion.to_boxes(t.mean[rows]),
            scores=t.score[rows], classes=t.cls[rows].astype(class_dtype, copy=False),
            detection=t.detection[rows],
        )
