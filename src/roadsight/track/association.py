"""Matching tracks to detections: IoU cost, class gate, Hungarian assignment."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of (A, 4) and (B, 4) x1 y1 x2 y2 boxes -> (A, B).

    Written coordinate by coordinate on (A, B) arrays: no (A, B, 2) temporaries or reductions,
    because at tracking sizes (tens of boxes) numpy's per-call cost is the whole cost.
    """
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    a = a.T[:, :, None]   # (4, A, 1)
    b = b.T               # (4, B)
    inter = (np.maximum(np.minimum(a[2], b[2]) - np.maximum(a[0], b[0]), 0.0)
             * np.maximum(np.minimum(a[3], b[3]) - np.maximum(a[1], b[1]), 0.0))
    area_a = np.maximum(a[2] - a[0], 0.0) * np.maximum(a[3] - a[1], 0.0)
    area_b = np.maximum(b[2] - b[0], 0.0) * np.maximum(b[3] - b[1], 0.0)
    # A union of zero (two empty boxes) has an intersection of zero: IoU 0.
    return inter / np.maximum(area_a + area_b - inter, 1e-12)


class Assignment(NamedTuple):
    """Matched pairs (``track_rows[k]`` with ``detection_cols[k]``) and what stayed unmatched.

    A named tuple, not a dataclass: one is built per association stage, several per frame,
    and a tuple is the cheapest object Python builds.
    """

    track_rows: np.ndarray
    detection_cols: np.ndarray
    unmatched_tracks: np.ndarray
    unmatched_detections: np.ndarray

    @property
    def matches(self) -> np.ndarray:
        """(K, 2) pairs (row into tracks, column into detections)."""
        return np.stack([self.track_rows, self.detection_cols], axis=1)


def assign(similarity: np.ndarray, min_similarity: float) -> Assignment:
    """Hungarian assignment maximising total similarity; pairs below the gate are dropped.

    Pairs under ``min_similarity`` are set to zero *before* solving, so the solver never trades
    a good pair for a gated one (the reference SORT solves first and filters after, see
    ``assign_sort_reference``; gating first is the cleaner rule, used by our tracker). When no
    pair passes the gate there is nothing to solve.
    """
    n_tracks, n_dets = similarity.shape
    gated = np.where(similarity >= min_similarity, similarity, 0.0)
    if n_tracks == 0 or n_dets == 0 or not gated.any():
        none = np.zeros(0, np.int64)
        return Assignment(none, none, np.arange(n_tracks), np.arange(n_dets))
    rows, cols = linear_sum_assignment(gated, maximize=True)
    keep = gated[rows, cols] > 0
    return _assignment(rows[keep], cols[keep], n_tracks, n_dets)


def assign_sort_reference(similarity: np.ndarray, min_similarity: float) -> Assignment:
    """The reference SORT's association: solve on the raw IoU, then drop pairs under the gate.

    ``associate_detections_to_trackers`` in abewley/sort: when every track and every detection
    has at most one partner strictly above the gate, those pairs are the answer; otherwise the
    Hungarian solver maximises the total IoU over *all* pairs, and any chosen pair under the
    gate is then unmatched. Unlike ``assign``, a sub-gate pair can win the solve and so
    leave a good pair unmatched; the SORT baseline keeps that behaviour on purpose.
    """
    n_tracks, n_dets = similarity.shape
    if n_tracks == 0 or n_dets == 0:
        none = np.zeros(0, np.int64)
        return Assignment(none, none, np.arange(n_tracks), np.arange(n_dets))
    above = similarity > min_similarity
    if above.sum(axis=0).max() <= 1 and above.sum(axis=1).max() <= 1:
        rows, cols = np.nonzero(above)
    else:
        rows, cols = linear_sum_assignment(similarity, maximize=True)
    keep = similarity[rows, cols] >= min_similarity
    return _assignment(rows[keep], cols[keep], n_tracks, n_dets)


def _assignment(rows: np.ndarray, cols: np.ndarray, n_tracks: int, n_dets: int) -> Assignment:
    """The matched pairs and, in index order, the rows and columns left free."""
    free_tracks, free_dets = np.ones(n_tracks, bool), np.ones(n_dets, bool)
    free_tracks[rows] = False
    free_dets[cols] = False
    return Assignment(rows.astype(np.int64), cols.astype(np.int64),
                      np.flatnonzero(free_tracks), np.flatnonzero(free_dets))


def class_gated_iou(track_boxes: np.ndarray, track_classes: np.ndarray,
                    det_boxes: np.ndarray, det_classes: np.ndarray) -> np.ndarray:
    """IoU, zero where the classes differ: one track keeps one class for its whole life."""
    iou = iou_matrix(track_boxes, det_boxes)
    same = track_classes[:, None] == det_classes[None, :]
    return np.where(same, iou, 0.0)
