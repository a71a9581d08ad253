"""Our tracker: ByteTrack's two-stage association plus OC-SORT's observation-centric recovery.

Per frame, in this order (each rule is marked where it is implemented below):

1. Predict every track with the height-scaled Kalman filter (``kalman.XyahMotion``); a lost
   track's height velocity is zeroed so a coasting box does not grow or shrink without end.
2. **High stage** (ByteTrack): confirmed tracks, tracked *and* lost, against detections with
   score >= ``high_score``, IoU of the predicted box >= ``high_iou``.
3. **Low stage** (ByteTrack): tracks that were tracked in the previous frame and are still
   unmatched, against detections with ``low_score`` <= score < ``high_score``, IoU >=
   ``low_iou``. Low-score boxes are mostly occluded objects: they keep a track alive but never
   start one.
4. **Observation recovery** (OC-SORT's OCR): still-unmatched confirmed tracks against the
   remaining high-score detections, by IoU with the track's *last observed* box (not the
   prediction, which drifts while the object is hidden), IoU >= ``recovery_iou``, for tracks
   missed at most ``recovery_frames`` frames.
5. Tentative tracks (born last frame) against the remaining high-score detections, IoU >=
   ``tentative_iou``; an unmatched tentative track is dropped (a one-frame false positive).
6. Remaining detections with score >= ``new_track_score`` start tentative tracks; a track is
   confirmed after ``min_hits`` consecutive hits (immediately in a sequence's first frame).
   **One object, one track**: a leftover that overlaps, by IoU >= ``birth_overlap``, a
   detection of its class that a track holds in this frame *and scored higher* is taken for
   that object's second box (what NMS leaves standing below its IoU threshold) and starts
   nothing. Learned temporal detectors (the F&D model's rescored candidates) emit such boxes
   beside most cars; every one of them became a short false track. The default, 0.3, is the
   association gate: a box that close to a tracked one would be matched to it, were it free.
7. A confirmed track that is re-found after a gap of g > 1 frames is **re-updated along a
   virtual path** (OC-SORT's ORU): from the filter state at its last observation, predict and
   update g times with boxes interpolated linearly to the new observation. This removes the
   velocity error accumulated while coasting, which otherwise breaks the next frames' matches.
8. An unmatched confirmed track becomes lost; it is deleted after ``lost_buffer`` missed frames.

Reported per frame: confirmed tracks matched in that frame, with the box of the detection
they matched (``report_box="detection"``) or the filter's posterior (``"filter"``). The
filter exists to predict where to look; in the frame it is matched, the detection is the
better estimate of the box, for learned detections and for label-like ones alike (the
posterior lags a box that changes size, and its smoothing is tuned for association).
Every association is also gated by class: a track keeps one class for its whole life.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from roadsight.core.errors import ConfigError
from roadsight.track.association import assign, class_gated_iou
from roadsight.track.kalman import XyahMotion
from roadsight.track.state import FrameTracks, TableTracker

REPORT_BOXES = ("detection", "filter")


@dataclass(frozen=True)
class ByteTrackConfig:
    """Thresholds of our tracker (defaults: ByteTrack's published values where it has one)."""

    high_score: float = 0.5
    low_score: float = 0.1
    new_track_score: float = 0.6
    high_iou: float = 0.2
    low_iou: float = 0.5
    tentative_iou: float = 0.3
    recovery: bool = True
    recovery_iou: float = 0.3
    recovery_frames: int = 10
    virtual_reupdate: bool = True
    min_hits: int = 2
    lost_buffer: int = 30
    birth_overlap: float = 0.3
    report_box: str = "detection"

    def __post_init__(self) -> None:
        if self.report_box not in REPORT_BOXES:
            raise ConfigError(f"report_box must be one of {', '.join(REPORT_BOXES)}, "
                              f"not {self.report_box!r}")


class ByteTracker(TableTracker):
    """ByteTrack-style online multi-class tracker with OC-SORT recovery (module docstring)."""

    def __init__(self, config: ByteTrackConfig | None = None) -> None:
        self.config = config or ByteTrackConfig()
        self.motion = XyahMotion()
        self.reset()

    # ------------------------------------------------------------------ the frame step

    def update(self, boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray) -> FrameTracks:
        """Advance one frame with this frame's detections; return the tracks it reports.

        Every stage works on index arrays into the track table and into one IoU matrix of
        all predicted boxes against all detections (computed once, sliced per stage).
        """
        cfg = self.config
        self.frame += 1
        boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
        t = self.tracks
        misses, confirmed = t.misses, t.confirmed

        # 1. predict; lost tracks stop changing size
        t.mean[misses > 0, 7] = 0.0
        t.mean, t.cov = self.motion.predict(t.mean, t.cov)
        similarity = class_gated_iou(self.motion.to_boxes(t.mean), t.cls, boxes, classes)
        matched_detection = np.full(len(t), -1, np.int64)

        def match(rows: np.ndarray, det: np.ndarray, gate: float,
                  on_last_box: bool = False) -> tuple[np.ndarray, np.ndarray]:
            """Assign track ``rows`` to detections ``det``; return what stays unmatched."""
            if len(rows) == 0 or len(det) == 0:
                return rows, det
            if on_last_box:
                pairs = class_gated_iou(t.last_box[rows], t.cls[rows], boxes[det], classes[det])
            else:
                pairs = similarity[rows][:, det]
            result = assign(pairs, gate)
            matched_detection[rows[result.track_rows]] = det[result.detection_cols]
            return rows[result.unmatched_tracks], det[result.unmatched_detections]

        high = np.flatnonzero(scores >= cfg.high_score)
        low = np.flatnonzero((scores >= cfg.low_score) & (scores < cfg.high_score))
        # 2. high stage: all confirmed tracks (tracked and lost) x high-score detections
        rest, high = match(np.flatnonzero(confirmed), high, cfg.high_iou)
        # 3. low stage: only tracks that were tracked last frame x low-score detections
        missed_tracked, _ = match(rest[misses[rest] == 0], low, cfg.low_iou)
        rest = np.concatenate([rest[misses[rest] > 0], missed_tracked])
        # 4. observation-centric recovery on the last observed box
        if cfg.recovery:
            _, high = match(rest[misses[rest] < cfg.recovery_frames], high, cfg.recovery_iou,
                            on_last_box=True)
        # 5. tentative tracks x remaining high-score detections
        _, high = match(np.flatnonzero(~confirmed), high, cfg.tentative_iou)

        matched = np.flatnonzero(matched_detection >= 0)
        det = matched_detection[matched]
        self._observe(matched, det, boxes)
        t.detection = matched_detection
        t.snapshot_mean[matched], t.snapshot_cov[matched] = t.mean[matched], t.cov[matched]
        t.last_box[matched], t.last_frame[matched] = boxes[det], self.frame
        t.hit_streak[matched] += 1
        t.misses[matched] = 0
        t.score[matched] = scores[det]
        t.confirmed[matched] |= t.hit_streak[matched] >= cfg.min_hits
        # 8. unmatched confirmed tracks coast; unmatched tentative ones are dropped
        unmatched = matched_detection < 0
        coasting = unmatched & confirmed
        t.misses[coasting] += 1
        t.hit_streak[coasting] = 0
        keep = ~(unmatched & ~confirmed) & (t.misses <= cfg.lost_buffer)
        if not keep.all():
            self.tracks = t.select(keep)

        # 6. births from confident leftovers that are not a tracked object's second box
        born = self._not_second_boxes(high[scores[high] >= cfg.new_track_score],
                                      det, boxes, scores, classes)
        self._start_tracks(boxes[born], scores[born], classes[born], born,
                           confirmed=self.frame == 0 or cfg.min_hits <= 1)
        t = self.tracks
        shown = t.confirmed & (t.detection >= 0)
        frame = self._report(shown, classes.dtype)
        if cfg.report_box == "detection":
            frame = replace(frame, boxes=boxes[t.detection[shown]])
        return frame

    def _not_second_boxes(self, candidates: np.ndarray, held: np.ndarray, boxes: np.ndarray,
                          scores: np.ndarray, classes: np.ndarray) -> np.ndarray:
        """``candidates`` less those overlapping a higher-scored held detection (rule 6)."""
        if len(candidates) == 0 or len(held) == 0:
            return candidates
        overlap = class_gated_iou(boxes[held], classes[held], boxes[candidates],
                                  classes[candidates])
        overlap[scores[held][:, None] <= scores[candidates][None, :]] = 0.0
        return candidates[overlap.max(0) < self.config.birth_overlap]

    def _observe(self, rows: np.ndarray, det: np.ndarray, boxes: np.ndarray) -> None:
        """Kalman update of the matched ``rows`` in place (7. a virtual path after a gap)."""
        if len(rows) == 0:
            return
        t = self.tracks
        gap = self.frame - t.last_frame[rows]
        redo = (gap > 1) & self.config.virtual_reupdate
        direct = rows[~redo]
        if len(direct):
            t.mean[direct], t.cov[direct] = self.motion.update(t.mean[direct], t.cov[direct],
                                                               boxes[det[~redo]])
        if redo.any():
            self._reupdate_along_paths(rows[redo], boxes[det[redo]], gap[redo])

    def _reupdate_along_paths(self, rows: np.ndarray, observed: np.ndarray,
                              gap: np.ndarray) -> None:
        """OC-SORT ORU: replay each gap from the last observation with interpolated boxes.

        All re-found tracks step together, longest gap first, so that the tracks still on
        their path at step s are a prefix of the batch (slices, no gathering); the virtual
        boxes of every step are interpolated and converted to measurements in one go.
        """
        order = np.argsort(-gap, kind="stable")
        rows, observed, gap = rows[order], observed[order], gap[order]
        t = self.tracks
        mean, cov = t.snapshot_mean[rows], t.snapshot_cov[rows]
        last = t.last_box[rows]
        steps = np.arange(1, int(gap[0]) + 1)
        fraction = (steps[:, None] / gap[None, :])[:, :, None]          # (S, K, 1)
        virtual = last + (observed - last) * fraction                    # (S, K, 4)
        measured = self.motion.to_measurement(virtual.reshape(-1, 4)).reshape(virtual.shape)
        on_path = np.searchsorted(-gap, -steps, side="right")            # (S,) prefix sizes
        for step, k in enumerate(on_path):
            m, c = self.motion.predict(mean[:k], cov[:k])
            mean[:k], cov[:k] = self.motion.update_measured(m, c, measured[step, :k])
        t.mean[rows], t.cov[rows] = mean, cov
