"""One tracker per class, so that each class gets its own score thresholds.

Why: a detector's score scale differs by class. The focal-loss detector scores a found car
well above 0.5 but most found pedestrians between 0.3 and 0.5, so one threshold either
starves pedestrian tracks or floods car tracks with false boxes (issue 17's note: at 0.5
SORT's pedestrian HOTA on Base's val detections is 16.4, at 0.3 it is 22.2, while its car
HOTA drops from 65.3 to 59.6).

Both trackers gate every association by class (one track keeps one class), so classes never
interact inside them, and a tracker per class with that class's thresholds gives the same
tracks as one tracker would with per-class thresholds. Every class's tracker steps on every
frame, also the frames where its class has no detection: SORT's warm-up and our first-frame
confirmation count frames, not detections.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import fields, replace

import numpy as np

from roadsight.track.state import FrameTracks, OnlineTracker


class PerClassTracker:
    """Runs ``trackers[class]`` on that class's detections, ``fallback()`` for other classes.

    Track ids are renumbered to stay unique within a sequence across classes: in the order
    tracks are first reported, so they count up from 0 as a single tracker's do.
    """

    def __init__(self, trackers: Mapping[str, OnlineTracker],
                 fallback: Callable[[], OnlineTracker]) -> None:
        self.configured = dict(trackers)
        self.fallback = fallback
        self.reset()

    def reset(self) -> None:
        """Forget every track: the next ``update`` is the first frame of a sequence."""
        for tracker in self.configured.values():
            tracker.reset()
        self.trackers: dict[str, OnlineTracker] = dict(self.configured)
        self.frame = -1
        self._ids: dict[tuple[str, int], int] = {}

    def update(self, boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray) -> FrameTracks:
        """Advance every class's tracker one frame; return all their tracks, ids made unique."""
        self.frame += 1
        boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
        scores = np.asarray(scores, np.float64).reshape(-1)
        classes = np.asarray(classes)
        names = classes.astype(str)
        for name in np.unique(names):
            if name not in self.trackers:
                self.trackers[name] = self._caught_up(self.fallback())
        parts = []
        for name, tracker in self.trackers.items():
            index = np.flatnonzero(names == name)
            tracks = tracker.update(boxes[index], scores[index], classes[index])
            ids = np.array([self._global_id(name, int(i)) for i in tracks.track_id], np.int64)
            parts.append(replace(tracks, track_id=ids, detection=index[tracks.detection]))
        if not parts:   # no class configured and none detected yet
            return FrameTracks(np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0),
                               classes[:0], np.zeros(0, np.int64))
        return FrameTracks(*(np.concatenate([getattr(p, f.name) for p in parts])
                             for f in fields(FrameTracks)))

    def _caught_up(self, tracker: OnlineTracker) -> OnlineTracker:
        """A fresh tracker for a class first seen now, stepped through the frames it missed."""
        tracker.reset()
        for _ in range(self.frame):
            tracker.update(np.zeros((0, 4)), np.zeros(0), np.zeros(0, "<U1"))
        return tracker

    def _global_id(self, name: str, local: int) -> int:
        return self._ids.setdefault((name, local), len(self._ids))
