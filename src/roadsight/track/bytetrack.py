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
7. A confirmed track that is re-found after a gap of g > 1 frames is **re-updated along a
   virtual path** (OC-SORT's ORU): from the filter state at its last observation, predict and
   update g times with boxes interpolated linearly to the new observation. This removes the
   velocity error accumulated while coasting, which otherwise breaks the next frames' matches.
8. An unmatched confirmed track becomes lost; it is deleted after ``lost_buffer`` missed frames.

Reported per frame: confirmed tracks matched in that frame, with the filter's posterior box.
Every association is also gated by class: a track keeps one class for its whole life.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadsight.track.association import assign, class_gated_iou
from roadsight.track.kalman import XyahMotion
from roadsight.track.state import FrameTracks, Track, stack_state, store_state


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


class ByteTracker:
    """ByteTrack-style online multi-class tracker with OC-SORT recovery (module docstring)."""

    def __init__(self, config: ByteTrackConfig | None = None) -> None:
        self.config = config or ByteTrackConfig()
        self.motion = XyahMotion()
        self.reset()

    def reset(self) -> None:
        self.tracks: list[Track] = []
        self.frame = -1
        self._next_id = 0

    # ------------------------------------------------------------------ the frame step

    def update(self, boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray) -> FrameTracks:
        """Advance one frame with this frame's detections; return the tracks it reports.

        Track state is stacked once per frame and every stage works on index arrays into it
        (one batched filter step for all tracks, not one per track).
        """
        cfg = self.config
        self.frame += 1
        boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
        tracks = self.tracks
        mean, cov = stack_state(tracks, self.motion.dim)
        misses = np.asarray([t.misses for t in tracks], np.int64)
        confirmed = np.asarray([t.confirmed for t in tracks], bool)
        track_classes = np.asarray([t.cls for t in tracks], dtype=classes.dtype)
        last_boxes = np.asarray([t.last_box for t in tracks], np.float64).reshape(-1, 4)

        # 1. predict; lost tracks stop changing size
        mean[misses > 0, 7] = 0.0
        mean, cov = self.motion.predict(mean, cov)
        predicted = self.motion.to_boxes(mean)
        matched_detection = np.full(len(tracks), -1, np.int64)

        def match(rows: np.ndarray, reference: np.ndarray, det: np.ndarray,
                  gate: float) -> tuple[np.ndarray, np.ndarray]:
            """Assign track ``rows`` (boxes from ``reference``) to detections ``det``."""
            if len(rows) == 0 or len(det) == 0:
                return rows, det
            similarity = class_gated_iou(reference[rows], track_classes[rows], boxes[det],
                                         classes[det])
            result = assign(similarity, gate)
            matched_detection[rows[result.matches[:, 0]]] = det[result.matches[:, 1]]
            return rows[result.unmatched_tracks], det[result.unmatched_detections]

        high = np.flatnonzero(scores >= cfg.high_score)
        low = np.flatnonzero((scores >= cfg.low_score) & (scores < cfg.high_score))
        # 2. high stage: all confirmed tracks (tracked and lost) x high-score detections
        rest, high = match(np.flatnonzero(confirmed), predicted, high, cfg.high_iou)
        # 3. low stage: only tracks that were tracked last frame x low-score detections
        missed_tracked, _ = match(rest[misses[rest] == 0], predicted, low, cfg.low_iou)
        rest = np.concatenate([rest[misses[rest] > 0], missed_tracked])
        # 4. observation-centric recovery on the last observed box
        if cfg.recovery:
            recent = misses[rest] < cfg.recovery_frames
            still, high = match(rest[recent], last_boxes, high, cfg.recovery_iou)
            rest = np.concatenate([rest[~recent], still])
        # 5. tentative tracks x remaining high-score detections
        dropped, high = match(np.flatnonzero(~confirmed), predicted, high, cfg.tentative_iou)

        matched = np.flatnonzero(matched_detection >= 0)
        self._observe(matched, matched_detection[matched], mean, cov, boxes)
        store_state(tracks, mean, cov)
        for row in range(len(tracks)):
            tracks[row].detection = -1
        for row, det in zip(matched, matched_detection[matched], strict=True):
            track = tracks[row]
            track.snapshot = (mean[row], cov[row])
            track.last_box, track.last_frame = boxes[det], self.frame
            track.hits += 1
            track.hit_streak += 1
            track.misses = 0
            track.score = float(scores[det])
            track.detection = int(det)
            track.confirmed = track.confirmed or track.hit_streak >= cfg.min_hits
        # 8. unmatched confirmed tracks coast; unmatched tentative ones are dropped
        for row in rest:
            tracks[row].misses += 1
            tracks[row].hit_streak = 0
        gone = set(dropped.tolist())
        self.tracks = [t for row, t in enumerate(tracks)
                       if row not in gone and t.misses <= cfg.lost_buffer]

        # 6. births from confident leftovers
        for det in high[scores[high] >= cfg.new_track_score]:
            new_mean, new_cov = self.motion.initiate(boxes[det:det + 1])
            self.tracks.append(Track(
                track_id=self._next_id, cls=classes[det], mean=new_mean[0], cov=new_cov[0],
                score=float(scores[det]), last_box=boxes[det], last_frame=self.frame,
                confirmed=self.frame == 0 or cfg.min_hits <= 1, detection=int(det),
                snapshot=(new_mean[0], new_cov[0]),
            ))
            self._next_id += 1

        reported = [t for t in self.tracks if t.confirmed and t.detection >= 0]
        state, _ = stack_state(reported, self.motion.dim)
        return FrameTracks.from_tracks(reported, self.motion.to_boxes(state), classes.dtype)

    def _observe(self, rows: np.ndarray, det: np.ndarray, mean: np.ndarray, cov: np.ndarray,
                 boxes: np.ndarray) -> None:
        """Kalman update of the matched ``rows`` in place (7. a virtual path after a gap)."""
        if len(rows) == 0:
            return
        gap = self.frame - np.asarray([self.tracks[r].last_frame for r in rows])
        redo = (gap > 1) & self.config.virtual_reupdate
        direct = rows[~redo]
        if len(direct):
            mean[direct], cov[direct] = self.motion.update(mean[direct], cov[direct],
                                                           boxes[det[~redo]])
        if redo.any():
            self._reupdate_along_paths(rows[redo], boxes[det[redo]], gap[redo], mean, cov)

    def _reupdate_along_paths(self, rows: np.ndarray, observed: np.ndarray, gap: np.ndarray,
                              mean: np.ndarray, cov: np.ndarray) -> None:
        """OC-SORT ORU: replay each gap from the last observation with interpolated boxes.

        All re-found tracks step together; a track whose gap is shorter stops early.
        """
        tracks = [self.tracks[r] for r in rows]
        path_mean = np.array([t.snapshot[0] for t in tracks])
        path_cov = np.array([t.snapshot[1] for t in tracks])
        last = np.array([t.last_box for t in tracks])
        for step in range(1, int(gap.max()) + 1):
            active = np.flatnonzero(gap >= step)
            fraction = (step / gap[active])[:, None]
            virtual = last[active] + (observed[active] - last[active]) * fraction
            m, c = self.motion.predict(path_mean[active], path_cov[active])
            path_mean[active], path_cov[active] = self.motion.update(m, c, virtual)
        mean[rows], cov[rows] = path_mean, path_cov
