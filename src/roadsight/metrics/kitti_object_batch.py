"""All frames of an evaluation as flat numpy columns, and the box overlaps between them.

Matching needs, per frame, the overlap of every GT with every detection. Instead of a loop
over frames, the rows of all frames are stacked with a frame index, and the same-frame
pairs are enumerated at once (``same_frame_pairs``); the overlaps then are a handful of
array operations with the devkit's own arithmetic (``box_overlap``).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from roadsight.metrics.kitti_object_rules import (
    DONTCARE,
    MIN_HEIGHT,
    MIN_OVERLAP,
    TYPE_CODE,
    type_codes,
)

if TYPE_CHECKING:
    from roadsight.formats.kitti_object import ObjectLabels

# Smallest IoU threshold of any class: pairs at or below it can never match.
_LOOSEST_OVERLAP = min(MIN_OVERLAP.values())


@dataclass(frozen=True)
class FrameBatch:
    """All frames' ground truth and detections as flat columns with a frame index each."""

    n_frames: int
    gt_frame: np.ndarray  # (G,) int64, non-decreasing
    gt_code: np.ndarray  # (G,) int64 type code (rules.TYPE_CODE)
    gt_box: np.ndarray  # (G, 4)
    gt_truncated: np.ndarray  # (G,)
    gt_occluded: np.ndarray  # (G,)
    det_frame: np.ndarray  # (D,) int64, non-decreasing
    det_code: np.ndarray  # (D,)
    det_box: np.ndarray  # (D, 4)
    det_score: np.ndarray  # (D,)

    @functools.cached_property
    def gt_height(self) -> np.ndarray:
        return self.gt_box[:, 3] - self.gt_box[:, 1]

    @functools.cached_property
    def det_by_score(self) -> np.ndarray:
        """Detection indices by descending score (sorted once, shared by every class)."""
        return np.argsort(-self.det_score, kind="stable")

    @functools.cached_property
    def det_height(self) -> np.ndarray:
        # devkit cleanData: int32_t height = fabs(y1 - y2), i.e. cast (truncated) to int.
        return np.trunc(np.abs(self.det_box[:, 1] - self.det_box[:, 3]))


def _concat(parts: list[np.ndarray], empty_shape: tuple[int, ...], dtype) -> np.ndarray:
    return np.concatenate(parts).astype(dtype, copy=False) if parts else np.zeros(empty_shape,
                                                                                  dtype)


def batch_frames(gt: Sequence[ObjectLabels], det: Sequence[ObjectLabels]) -> FrameBatch:
    """Flatten per-frame ``ObjectLabels`` (ground truth and detections, aligned by position)."""
    gt_len = np.fromiter((len(f.type) for f in gt), np.int64, len(gt))
    det_len = np.fromiter((len(f.type) for f in det), np.int64, len(det))
    frames = np.arange(len(gt))
    return FrameBatch(
        n_frames=len(gt),
        gt_frame=np.repeat(frames, gt_len),
        gt_code=type_codes(_concat([f.type for f in gt], (0,), "<U14")),
        gt_box=_concat([f.bbox for f in gt], (0, 4), np.float64),
        gt_truncated=_concat([f.truncated for f in gt], (0,), np.float64),
        gt_occluded=_concat([f.occluded for f in gt], (0,), np.int64),
        det_frame=np.repeat(frames, det_len),
        det_code=type_codes(_concat([f.type for f in det], (0,), "<U14")),
        det_box=_concat([f.bbox for f in det], (0, 4), np.float64),
        det_score=_concat([f.score for f in det], (0,), np.float64),
    )


def batch_stacked(gt: ObjectLabels, gt_frame: np.ndarray, det: ObjectLabels,
                  det_frame: np.ndarray, n_frames: int) -> FrameBatch:
    """The batch of rows already stacked over frames (``read_*_stacked``), frame-sorted."""
    return FrameBatch(
        n_frames=n_frames,
        gt_frame=np.asarray(gt_frame, np.int64),
        gt_code=type_codes(gt.type),
        gt_box=np.asarray(gt.bbox, np.float64),
        gt_truncated=np.asarray(gt.truncated, np.float64),
        gt_occluded=np.asarray(gt.occluded, np.int64),
        det_frame=np.asarray(det_frame, np.int64),
        det_code=type_codes(det.type),
        det_box=np.asarray(det.bbox, np.float64),
        det_score=np.asarray(det.score, np.float64),
    )


def same_frame_pairs(a_frame: np.ndarray, b_frame: np.ndarray,
                     n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Every (a, b) position pair in the same frame, a-major; both inputs sorted by frame."""
    b_count = np.bincount(b_frame, minlength=n_frames)
    b_start = np.cumsum(b_count) - b_count
    per_a = b_count[a_frame]
    ia = np.repeat(np.arange(len(a_frame)), per_a)
    run_start = np.cumsum(per_a) - per_a
    offset = np.arange(len(ia)) - np.repeat(run_start, per_a)
    return ia, np.repeat(b_start[a_frame], per_a) + offset


def box_overlap(det: np.ndarray, gt: np.ndarray, union: bool) -> np.ndarray:
    """devkit imageBoxOverlap, row by row: IoU (criterion -1) or inter / det area (0).

    The same float64 operations in the same order as the C++, so that a test like
    "IoU > 0.7" decides exactly as the devkit does; no +1 pixel convention. Boxes are given
    column-wise, (4, N): x1, y1, x2, y2.
    """
    w = np.minimum(det[2], gt[2]) - np.maximum(det[0], gt[0])
    h = np.minimum(det[3], gt[3]) - np.maximum(det[1], gt[1])
    inter = w * h
    det_area = (det[2] - det[0]) * (det[3] - det[1])
    with np.errstate(invalid="ignore", divide="ignore"):
        if union:
            gt_area = (gt[2] - gt[0]) * (gt[3] - gt[1])
            out = inter / (det_area + gt_area - inter)
        else:
            out = inter / det_area
    return np.where((w <= 0) | (h <= 0), 0.0, out)


# Pairs examined at once: bounds memory when a result file holds thousands of boxes per frame.
_PAIR_CHUNK = 4_000_000


def overlapping_pairs(batch: FrameBatch, gt_rows: np.ndarray, det_rows: np.ndarray,
                      union: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Same-frame (GT, detection) pairs whose boxes intersect, with their overlap.

    Pairs are rejected on the x extent first (cheap, and most pairs of a frame do not
    overlap horizontally); a rejected pair has overlap 0 in the devkit too. Frames are
    taken in chunks of at most ``_PAIR_CHUNK`` pairs (one chunk for a KITTI-sized set).
    """
    gt_frame, det_frame = batch.gt_frame[gt_rows], batch.det_frame[det_rows]
    per_frame = (np.bincount(gt_frame, minlength=batch.n_frames)
                 * np.bincount(det_frame, minlength=batch.n_frames))
    chunk_of_frame = np.cumsum(per_frame) // _PAIR_CHUNK
    cuts = np.flatnonzero(np.diff(chunk_of_frame)) + 1
    bounds = [0, *cuts.tolist(), batch.n_frames]
    parts = []
    for first, last in itertools.pairwise(bounds):
        g_lo, g_hi = np.searchsorted(gt_frame, [first, last])
        d_lo, d_hi = np.searchsorted(det_frame, [first, last])
        parts.append(_overlaps(batch, gt_rows[g_lo:g_hi], det_rows[d_lo:d_hi], union))
    if len(parts) == 1:
        return parts[0]
    return tuple(np.concatenate(column) for column in zip(*parts, strict=True))


def _overlaps(batch: FrameBatch, gt_rows: np.ndarray, det_rows: np.ndarray,
              union: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ia, ib = same_frame_pairs(batch.gt_frame[gt_rows], batch.det_frame[det_rows],
                              batch.n_frames)
    g, j = gt_rows[ia], det_rows[ib]
    gt_cols, det_cols = batch.gt_box.T, batch.det_box.T
    cross = (np.minimum(det_cols[2][j], gt_cols[2][g])
             - np.maximum(det_cols[0][j], gt_cols[0][g])) > 0
    g, j = g[cross], j[cross]
    overlap = box_overlap(det_cols[:, j], gt_cols[:, g], union)
    hit = overlap > 0
    return g[hit], j[hit], overlap[hit]


def may_absorb(batch: FrameBatch, of_class: np.ndarray, legacy: bool) -> np.ndarray:
    """Detections that can take a GT in some difficulty: those ``of_class``, and (current
    rules) any box too small for Easy, which the devkit marks "ignored" whatever its class."""
    if legacy:
        return of_class
    return of_class | (batch.det_height < max(MIN_HEIGHT))


def loose_pairs(batch: FrameBatch, det_rows: np.ndarray) -> tuple[np.ndarray, ...]:
    """All same-frame (GT, detection) pairs with IoU above the loosest class threshold.

    Only GT of an evaluated or neighbour class and the given detections take part.
    """
    gt_rows = np.flatnonzero(np.isin(batch.gt_code, [
        TYPE_CODE[name] for name in ("Car", "Van", "Pedestrian", "Person_sitting", "Cyclist")]))
    g, j, iou = overlapping_pairs(batch, gt_rows, det_rows, union=True)
    close = iou > _LOOSEST_OVERLAP
    return g[close], j[close], iou[close]


def dontcare_overlap(batch: FrameBatch, det_rows: np.ndarray) -> np.ndarray:
    """(D,) largest inter / detection area over the DontCare boxes of each detection's frame."""
    dc_rows = np.flatnonzero(batch.gt_code == DONTCARE)
    best = np.zeros(len(batch.det_code))
    _, j, overlap = overlapping_pairs(batch, dc_rows, det_rows, union=False)
    np.maximum.at(best, j, overlap)
    return best
