"""SORT (Bewley et al., 2016): the baseline every tracking report compares against.

Rules, exactly as the spec describes them:
- motion: Kalman filter on (u, v, s, r) + (u', v', s') (``kalman.SortMotion``);
- association: Hungarian on IoU between predicted track boxes and detections, IoU gate 0.3
  (we also require the same class: the tracker is multi-class, one class per track);
- a track is reported once it has ``min_hits`` = 3 consecutive matched frames, and only in
  frames where it is matched (SORT never reports a coasting track);
- a track dies after ``max_age`` = 1 missed frame;
- every unmatched detection starts a track. SORT has no notion of low-score detections; its
  authors fed it confident detections only, so we keep those with score >= ``min_score``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadsight.track.association import assign, class_gated_iou
from roadsight.track.kalman import SortMotion
from roadsight.track.state import FrameTracks, Track, stack_state, store_state


@dataclass(frozen=True)
class SortConfig:
    """SORT's parameters (defaults = the published baseline)."""

    min_hits: int = 3
    max_age: int = 1
    iou_gate: float = 0.3
    min_score: float = 0.5


class SortTracker:
    """The SORT baseline; see the module docstring for its rules."""

    def __init__(self, config: SortConfig | None = None) -> None:
        self.config = config or SortConfig()
        self.motion = SortMotion()
        self.reset()

    def reset(self) -> None:
        self.tracks: list[Track] = []
        self.frame = -1
        self._next_id = 0

    def update(self, boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray) -> FrameTracks:
        """Advance one frame with this frame's detections; return the tracks it reports."""
        cfg = self.config
        self.frame += 1
        keep = scores >= cfg.min_score
        index = np.flatnonzero(keep)
        boxes, scores, classes = boxes[keep], scores[keep], classes[keep]

        mean, cov = self.motion.predict(*stack_state(self.tracks, self.motion.dim))
        store_state(self.tracks, mean, cov)
        predicted = self.motion.to_boxes(mean)
        track_classes = np.asarray([t.cls for t in self.tracks], dtype=classes.dtype)
        result = assign(class_gated_iou(predicted, track_classes, boxes, classes), cfg.iou_gate)

        for track in self.tracks:
            track.detection = -1
        if len(result.matches):
            rows, cols = result.matches[:, 0], result.matches[:, 1]
            matched = [self.tracks[r] for r in rows]
            new_mean, new_cov = self.motion.update(mean[rows], cov[rows], boxes[cols])
            store_state(matched, new_mean, new_cov)
            for track, col in zip(matched, cols, strict=True):
                track.hits += 1
                track.hit_streak += 1
                track.misses = 0
                track.score = float(scores[col])
                track.detection = int(index[col])
        for row in result.unmatched_tracks:
            track = self.tracks[row]
            track.misses += 1
            track.hit_streak = 0
        self.tracks = [t for t in self.tracks if t.misses < cfg.max_age]

        for col in result.unmatched_detections:
            new_mean, new_cov = self.motion.initiate(boxes[col:col + 1])
            self.tracks.append(Track(
                track_id=self._next_id, cls=classes[col], mean=new_mean[0], cov=new_cov[0],
                score=float(scores[col]), last_box=boxes[col], last_frame=self.frame,
                detection=int(index[col]),
            ))
            self._next_id += 1

        reported = [t for t in self.tracks if t.detection >= 0 and t.hit_streak >= cfg.min_hits]
        state, _ = stack_state(reported, self.motion.dim)
        return FrameTracks.from_tracks(reported, self.motion.to_boxes(state), classes.dtype)
