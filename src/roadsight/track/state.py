"""What a tracker keeps per track and returns per frame, shared by SORT and our tracker."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass
class Track:
    """One object's motion state and bookkeeping (mutable: trackers update it in place).

    ``hits``: frames with a matched detection; ``hit_streak``: consecutive ones up to now;
    ``misses``: consecutive frames without one; ``last_box`` / ``last_frame``: the latest
    *observation* (the detection, not the filter's estimate) — what observation-centric
    recovery matches against; ``snapshot``: the filter state right after that observation.
    """

    track_id: int
    cls: object
    mean: np.ndarray
    cov: np.ndarray
    score: float
    last_box: np.ndarray
    last_frame: int
    hits: int = 1
    hit_streak: int = 1
    misses: int = 0
    confirmed: bool = False
    detection: int = -1   # index of the detection matched in the current frame, -1 if none
    snapshot: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)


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

    @classmethod
    def from_tracks(cls, tracks: list[Track], boxes: np.ndarray,
                    class_dtype: np.dtype) -> FrameTracks:
        return cls(
            track_id=np.asarray([t.track_id for t in tracks], np.int64),
            boxes=boxes.reshape(-1, 4),
            scores=np.asarray([t.score for t in tracks], np.float64),
            classes=np.asarray([t.cls for t in tracks], dtype=class_dtype),
            detection=np.asarray([t.detection for t in tracks], np.int64),
        )


class OnlineTracker(Protocol):
    """Frame-by-frame tracker: ``reset()`` at a sequence start, then ``update`` per frame."""

    def reset(self) -> None: ...

    def update(self, boxes: np.ndarray, scores: np.ndarray,
               classes: np.ndarray) -> FrameTracks: ...


def stack_state(tracks: list[Track], dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(T, n) means and (T, n, n) covariances of ``tracks`` for one batched filter step."""
    if not tracks:
        return np.zeros((0, dim)), np.zeros((0, dim, dim))
    return np.array([t.mean for t in tracks]), np.array([t.cov for t in tracks])


def store_state(tracks: list[Track], mean: np.ndarray, cov: np.ndarray) -> None:
    for i, track in enumerate(tracks):
        track.mean, track.cov = mean[i], cov[i]
