"""The devkit's two greedy matching passes, vectorised over all frames at once.

The devkit (``computeStatistics``) walks the ground truth of each image in file order and
gives each box one still-unassigned detection: in pass 1 the highest-scoring candidate (to
collect true-positive scores), in pass 2, once per score threshold, the highest-IoU counted
candidate (an ignored one only if no counted one qualifies). Done literally that is
frames x thresholds x GT x detections Python iterations. Two observations make it numpy work:

* A GT whose candidate detections are candidates of no other GT ("simple") cannot be affected
  by the greedy order, so its choice at threshold t is the best candidate among those scoring
  >= t. Walking its candidates by descending score, the choice is a running maximum, and its
  effect on TP / FP / FN changes only at those scores: a few events per GT, summed over
  thresholds with one histogram.
* The rest ("shared" candidates, e.g. two overlapping pedestrians) need the greedy order, but
  only within a frame: round r handles the r-th such GT of every frame at once, for all
  thresholds at once.

FP counting needs no pairing: FP(t) = counted detections scoring >= t that are neither
assigned nor inside a DontCare region, and both "assigned" and "inside" are per-detection
flags, so FP(t) = sum of w over counted detections >= t minus sum of w over assigned ones,
with w = 1 - inside_dontcare.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from roadsight.metrics.kitti_object_batch import FrameBatch, may_absorb
from roadsight.metrics.kitti_object_rules import (
    MIN_OVERLAP,
    NEIGHBOUR,
    NO_DETECTION,
    TYPE_CODE,
    det_states,
    gt_states,
    score_thresholds,
)


@dataclass(frozen=True)
class ClassView:
    """The rows that can matter for one class, renumbered 0.., and their candidate pairs.

    GT: the class and its neighbour (everything else is skipped in every difficulty).
    Detections: the class, and boxes small enough to be "ignored" in some difficulty. The
    pairs are sorted by GT, then score descending, then detection index: within a GT that
    is the devkit's pass-1 preference (highest score, first in file order on ties).
    """

    gt_code: np.ndarray
    gt_height: np.ndarray
    gt_truncated: np.ndarray
    gt_occluded: np.ndarray
    gt_frame: np.ndarray
    det_code: np.ndarray
    det_height: np.ndarray
    det_weight: np.ndarray  # 1 - inside a DontCare region (inter / det area > threshold)
    det_by_score: np.ndarray  # detection order, score descending
    det_score_desc: np.ndarray
    g: np.ndarray
    j: np.ndarray
    score: np.ndarray
    iou_rank: np.ndarray  # rank of (IoU, -j): the devkit's pass-2 preference among counted
    j_by_iou_rank: np.ndarray


def class_view(batch: FrameBatch, cls: str, legacy: bool,
               pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
               dontcare_overlap: np.ndarray) -> ClassView:
    """Select the rows of ``cls`` and its candidate pairs out of all loosely overlapping ones."""
    gt_rows = np.flatnonzero(_gt_may_count(batch.gt_code, cls))
    det_rows = np.flatnonzero(may_absorb(batch, batch.det_code == TYPE_CODE[cls], legacy))
    gt_local = np.full(len(batch.gt_code), -1, np.int64)
    gt_local[gt_rows] = np.arange(len(gt_rows))
    det_local = np.full(len(batch.det_code), -1, np.int64)
    det_local[det_rows] = np.arange(len(det_rows))
    g, j, iou = pairs
    g, j = gt_local[g], det_local[j]
    keep = (iou > MIN_OVERLAP[cls]) & (g >= 0) & (j >= 0)
    g, j, iou = g[keep], j[keep], iou[keep]
    det_score = batch.det_score[det_rows]
    score = det_score[j]
    order = np.lexsort((j, -score, g))
    g, j, iou, score = g[order], j[order], iou[order], score[order]
    by_iou = np.lexsort((-j, iou))
    rank = np.empty(len(g), np.int64)
    rank[by_iou] = np.arange(len(g))
    by_score = det_local[batch.det_by_score]
    by_score = by_score[by_score >= 0]  # the class's detections, still by descending score
    return ClassView(
        gt_code=batch.gt_code[gt_rows], gt_height=batch.gt_height[gt_rows],
        gt_truncated=batch.gt_truncated[gt_rows], gt_occluded=batch.gt_occluded[gt_rows],
        gt_frame=batch.gt_frame[gt_rows], det_code=batch.det_code[det_rows],
        det_height=batch.det_height[det_rows],
        det_weight=(dontcare_overlap[det_rows] <= MIN_OVERLAP[cls]).astype(np.float64),
        det_by_score=by_score, det_score_desc=det_score[by_score],
        g=g, j=j, score=score, iou_rank=rank, j_by_iou_rank=j[by_iou])


def _gt_may_count(code: np.ndarray, cls: str) -> np.ndarray:
    neighbour = NEIGHBOUR[cls]
    same = code == TYPE_CODE[cls]
    return same | (code == TYPE_CODE[neighbour]) if neighbour else same


@dataclass(frozen=True)
class CellCounts:
    """One class x difficulty: the score thresholds and TP / FP / FN at each of them."""

    n_gt: int
    thresholds: np.ndarray  # descending; empty when no TP exists
    tp: np.ndarray
    fp: np.ndarray
    fn: np.ndarray
    # (TP, FP, FN) with every detection kept: what a cell without any threshold reports.
    all_kept: tuple[int, int, int]


def _segment_starts(keys: np.ndarray) -> np.ndarray:
    start = np.ones(len(keys), bool)
    start[1:] = keys[1:] != keys[:-1]
    return start


def greedy_rounds(g: np.ndarray, j: np.ndarray, priority: np.ndarray, score: np.ndarray,
                  rank: np.ndarray,
                  thresholds: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The devkit's GT-order greedy for GTs that share candidates, all frames at once.

    ``rank`` is each edge's GT position among such GTs of its frame: round r assigns the
    r-th GT of every frame, for every threshold (detections scoring below it are out), the
    highest-priority candidate not yet taken. Returns the chosen (edge index, threshold index).
    """
    none = np.zeros(0, np.int64)
    if not len(g):
        return none, none
    order = np.lexsort((-priority, g, rank))
    g, j, score, rank = g[order], j[order], score[order], rank[order]
    _, local_j = np.unique(j, return_inverse=True)
    group = np.cumsum(_segment_starts(g)) - 1
    n_groups = group[-1] + 1
    n_thresholds = 1 if thresholds is None else len(thresholds)
    assigned = np.zeros((n_thresholds, local_j.max() + 1), bool)
    bounds = np.searchsorted(rank, np.arange(rank[-1] + 2))
    chosen_e, chosen_t = [], []
    for lo, hi in itertools.pairwise(bounds.tolist()):
        if hi == lo:  # pass 1 may have dropped every candidate of a round
            continue
        eligible = ~assigned[:, local_j[lo:hi]]  # (T, edges of this round)
        if thresholds is not None:
            eligible &= score[None, lo:hi] >= thresholds[:, None]
        t_idx, e_idx = np.divmod(np.flatnonzero(eligible), hi - lo)
        first = _segment_starts(t_idx * n_groups + group[lo:hi][e_idx])
        t_idx, e_idx = t_idx[first], e_idx[first] + lo
        assigned[t_idx, local_j[e_idx]] = True
        chosen_e.append(e_idx)
        chosen_t.append(t_idx)
    if not chosen_e:
        return none, none
    return order[np.concatenate(chosen_e)], np.concatenate(chosen_t)


def _shared_ranks(g: np.ndarray, shared_gt: np.ndarray, gt_frame: np.ndarray) -> np.ndarray:
    """Each edge's GT position among the shared-candidate GTs of its frame (file order)."""
    rows = np.flatnonzero(shared_gt)
    frame = gt_frame[rows]
    starts = _segment_starts(frame)
    first = np.maximum.accumulate(np.where(starts, np.arange(len(rows)), 0))
    rank = np.full(len(shared_gt), -1, np.int64)
    rank[rows] = np.arange(len(rows)) - first
    return rank[g]


def evaluate_cell(view: ClassView, cls: str, difficulty: int, legacy: bool) -> CellCounts:
    """devkit eval_class for one class and difficulty: thresholds and TP / FP / FN."""
    n_det = len(view.det_code)
    gstate = gt_states(view.gt_code, view.gt_height, view.gt_truncated, view.gt_occluded,
                       cls, difficulty, legacy)
    dstate = det_states(view.det_code, view.det_height, cls, difficulty, legacy)
    n_gt = int(np.count_nonzero(gstate == 0))
    keep = (gstate[view.g] >= 0) & (dstate[view.j] >= 0)
    g, j, score, iou_rank = view.g[keep], view.j[keep], view.score[keep], view.iou_rank[keep]
    gt_counted, det_counted = gstate[g] == 0, dstate[j] == 0
    shared_det = np.bincount(j, minlength=n_det) > 1
    shared_gt = np.zeros(len(gstate), bool)
    shared_gt[g[shared_det[j]]] = True
    shared = shared_gt[g]
    rank = _shared_ranks(g, shared_gt, view.gt_frame)

    # Pass 1: the highest-scoring candidate; counted GT + counted detection = a TP score.
    open1 = score > NO_DETECTION
    simple = np.flatnonzero(open1 & ~shared)
    best = simple[_segment_starts(g[simple])]
    tp_scores = [score[best[gt_counted[best] & det_counted[best]]]]
    cx = np.flatnonzero(open1 & shared)
    e, _ = greedy_rounds(g[cx], j[cx], -cx, score[cx], rank[cx], None)
    e = cx[e]
    tp_scores.append(score[e[gt_counted[e] & det_counted[e]]])
    thresholds = score_thresholds(np.concatenate(tp_scores), n_gt)

    # Pass 2, per threshold, plus one column with every detection kept (-inf).
    # Priority: counted detections by (IoU, first index), then ignored ones by index.
    at = np.append(thresholds, -np.inf)
    key = np.where(det_counted, n_det + iou_rank, n_det - 1 - j)
    simple = ~shared
    tp, covered, taken_weight = _simple_pass2(g[simple], key[simple], score[simple],
                                              gt_counted[simple], view, at)
    cx = np.flatnonzero(shared)
    e, t = greedy_rounds(g[cx], j[cx], key[cx], score[cx], rank[cx], at)
    e = cx[e]
    n_at = len(at)
    tp += np.bincount(t, weights=(gt_counted[e] & det_counted[e]).astype(float), minlength=n_at)
    covered += np.bincount(t, weights=gt_counted[e].astype(float), minlength=n_at)
    taken_weight += np.bincount(t, weights=det_counted[e] * view.det_weight[j[e]],
                                minlength=n_at)
    # Counted detections scoring >= t, outside DontCare: cumulative along descending score.
    kept = np.zeros(n_det + 1)
    np.cumsum(((dstate == 0) * view.det_weight)[view.det_by_score], out=kept[1:])
    fp = kept[np.searchsorted(-view.det_score_desc, -at, side="right")] - taken_weight
    tp, fp, fn = (np.rint(x).astype(np.int64) for x in (tp, fp, n_gt - covered))
    return CellCounts(n_gt, thresholds, tp[:-1], fp[:-1], fn[:-1],
                      (int(tp[-1]), int(fp[-1]), int(fn[-1])))


def _simple_pass2(g: np.ndarray, key: np.ndarray, score: np.ndarray, gt_counted: np.ndarray,
                  view: ClassView,
                  at: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pass 2 for GTs with exclusive candidates, as events along descending score.

    Edges arrive sorted by GT then descending score, so a running maximum of the priority
    key is the GT's choice once every candidate down to that score is eligible; a GT's
    TP / covered / assigned-weight only change where that choice changes.
    """
    n_det = len(view.det_code)
    span = n_det + len(view.g) + 1
    base = g * span
    best = np.maximum.accumulate(base + key) - base
    counted = best >= n_det
    chosen_j = np.where(counted, view.j_by_iou_rank[np.where(counted, best - n_det, 0)],
                        n_det - 1 - best)
    start = _segment_starts(g)
    n = len(at)
    first = n - np.searchsorted(at[::-1], score, side="right")
    sums = []
    for value in (gt_counted & counted, gt_counted, counted * view.det_weight[chosen_j]):
        value = value.astype(np.float64)
        delta = value.copy()
        delta[1:] -= value[:-1]
        delta[start] = value[start]
        sums.append(np.cumsum(np.bincount(first, weights=delta, minlength=n + 1)[:n],
                              dtype=np.float64))
    return sums[0], sums[1], sums[2]
