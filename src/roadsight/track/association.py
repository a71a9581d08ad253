"""Matching tracks to detections: IoU cost, class gate, Hungarian assignment."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of (A, 4) and (B, 4) x1 y1 x2 y2 boxes -> (A, B)."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0.0, None), axis=2)
    area_a = np.prod(np.clip(a[:, 2:] - a[:, :2], 0.0, None), axis=1)
    area_b = np.prod(np.clip(b[:, 2:] - b[:, :2], 0.0, None), axis=1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


@dataclass(frozen=True)
class Assignment:
    """Index pairs (row into tracks, column into detections) and what stayed unmatched."""

    matches: np.ndarray        # (K, 2) int
    unmatched_tracks: np.ndarray
    unmatched_detections: np.ndarray


def assign(similarity: np.ndarray, min_similarity: float) -> Assignment:
    """Hungarian assignment maximising total similarity; pairs below the gate are dropped.

    Pairs under ``min_similarity`` are set to zero *before* solving, so the solver never trades
    a good pair for a gated one (SORT solves first and filters after; gating first is the
    cleaner rule and gives the same answer whenever no gated pair is worth taking).
    """
    n_tracks, n_dets = similarity.shape
    if n_tracks == 0 or n_dets == 0:
        return Assignment(np.zeros((0, 2), np.int64), np.arange(n_tracks), np.arange(n_dets))
    gated = np.where(similarity >= min_similarity, similarity, 0.0)
    rows, cols = linear_sum_assignment(gated, maximize=True)
    keep = gated[rows, cols] > 0
    rows, cols = rows[keep], cols[keep]
    free_tracks, free_dets = np.ones(n_tracks, bool), np.ones(n_dets, bool)
    free_tracks[rows] = False
    free_dets[cols] = False
    return Assignment(
        matches=np.stack([rows, cols], axis=1).astype(np.int64),
        unmatched_tracks=np.flatnonzero(free_tracks),
        unmatched_detections=np.flatnonzero(free_dets),
    )


def class_gated_iou(track_boxes: np.ndarray, track_classes: np.ndarray,
                    det_boxes: np.ndarray, det_classes: np.ndarray) -> np.ndarray:
    """IoU, zero where the classes differ: one track keeps one class for its whole life."""
    iou = iou_matrix(track_boxes, det_boxes)
    same = track_classes[:, None] == det_classes[None, :]
    return np.where(same, iou, 0.0)
