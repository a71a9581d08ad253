"""SORT (Bewley et al., 2016): the baseline every tracking report compares against.

The life cycle follows the authors' reference implementation (``sort.py`` of abewley/sort,
``Sort(max_age=1, min_hits=3, iou_threshold=0.3)``), rule for rule:
- motion: Kalman filter on (u, v, s, r) + (u', v', s') (``kalman.SortMotion``), with the
  reference's noise settings;
- association: the reference's (``association.assign_sort_reference``): Hungarian on the IoU
  between predicted track boxes and detections, then a chosen pair below the gate 0.3 is no
  match (we also require the same class: the tracker is multi-class, one class per track, so
  IoU across classes counts as 0);
- ``hit_streak`` counts the matches since the last missed frame; the birth detection does not
  count (the reference starts a tracker at ``hit_streak = 0``);
- a track is reported in a frame only if it was matched (or born) in that frame, and only once
  ``hit_streak >= min_hits`` or while the sequence is still in its first ``min_hits``
  frames (so a track born after warm-up is first reported at its fourth consecutive
  detection);
- a track is deleted once its frames without a match exceed ``max_age``: with the default
  ``max_age = 1`` it survives one missed frame and dies at the second;
- every unmatched detection starts a track. SORT has no notion of low-score detections; its
  authors fed it confident detections only, so we keep those with score >= ``min_score``.
Tests check these rules against an independent frame-by-frame transcription of them
(``tests/track/test_sort_reference.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadsight.track.association import assign_sort_reference, class_gated_iou
from roadsight.track.kalman import SortMotion
from roadsight.track.state import FrameTracks, TableTracker


@dataclass(frozen=True)
class SortConfig:
    """SORT's parameters (defaults = the published baseline)."""

    min_hits: int = 3
    max_age: int = 1
    iou_gate: float = 0.3
    min_score: float = 0.5


class SortTracker(TableTracker):
    """The SORT baseline; see the module docstring for its rules."""

    def __init__(self, config: SortConfig | None = None) -> None:
        self.config = config or SortConfig()
        self.motion = SortMotion()
        self.reset()

    def update(self, boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray) -> FrameTracks:
        """Advance one frame with this frame's detections; return the tracks it reports."""
        cfg = self.config
        self.frame += 1
        index = np.flatnonzero(scores >= cfg.min_score)
        boxes, scores, classes = boxes[index], scores[index], classes[index]

        t = self.tracks
        t.mean, t.cov = self.motion.predict(t.mean, t.cov)
        result = assign_sort_reference(
            class_gated_iou(self.motion.to_boxes(t.mean), t.cls, boxes, classes), cfg.iou_gate)
        rows, cols = result.track_rows, result.detection_cols
        t.detection = np.full(len(t), -1, np.int64)
        if len(rows):
            t.mean[rows], t.cov[rows] = self.motion.update(t.mean[rows], t.cov[rows],
                                                           boxes[cols])
            t.hit_streak[rows] += 1
            t.misses[rows] = 0
            t.score[rows] = scores[cols]
            t.detection[rows] = index[cols]
        missed = result.unmatched_tracks
        t.misses[missed] += 1
        t.hit_streak[missed] = 0
        alive = t.misses <= cfg.max_age
        if not alive.all():
            self.tracks = t.select(alive)

        new = result.unmatched_detections
        self._start_tracks(boxes[new], scores[new], classes[new], index[new], confirmed=False,
                           hit_streak=0)
        t = self.tracks
        warming_up = self.frame < cfg.min_hits  # frames 0 .. min_hits - 1
        return self._report((t.detection >= 0) & ((t.hit_streak >= cfg.min_hits) | warming_up),
                            classes.dtype)
