"""The KITTI devkit's 2D rules as data, and the per-box decisions that follow from them.

Everything here cites ``evaluate_object.cpp`` (the version current since 2017); the full rule
list is ``shared/specs/kitti-object-eval.md``. Boxes are numpy float64 ``(N, 4)`` x1 y1 x2 y2.
"""

from __future__ import annotations

import numpy as np

# devkit: CLASS_NAMES; only these three are evaluated in 2D.
EVALUATED_CLASSES = ("Car", "Pedestrian", "Cyclist")
DIFFICULTIES = ("easy", "moderate", "hard")
# devkit: MIN_HEIGHT / MAX_OCCLUSION / MAX_TRUNCATION, indexed Easy, Moderate, Hard.
MIN_HEIGHT = (40, 25, 25)
MAX_OCCLUSION = (0, 1, 2)
MAX_TRUNCATION = (0.15, 0.3, 0.5)
# devkit: MIN_OVERLAP[IMAGE]; a match needs IoU strictly greater than this.
MIN_OVERLAP = {"Car": 0.7, "Pedestrian": 0.5, "Cyclist": 0.5}
# devkit cleanData: a neighbour class can absorb a detection but is never a TP or a miss.
NEIGHBOUR = {"Car": "Van", "Pedestrian": "Person_sitting", "Cyclist": None}
N_SAMPLE_PTS = 41
# devkit computeStatistics: NO_DETECTION starts the pass-1 score comparison, so a detection
# scoring at or below it can never be matched in pass 1.
NO_DETECTION = -10000000.0

# Codes for the KITTI type strings; anything else (never evaluated) gets OTHER.
TYPE_NAMES = ("Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc",
              "DontCare")
TYPE_CODE = {name: code for code, name in enumerate(TYPE_NAMES)}
OTHER = len(TYPE_NAMES)
DONTCARE = TYPE_CODE["DontCare"]


def canonical_class(name: str) -> str | None:
    """The devkit compares class names case-insensitively; map a name to its KITTI spelling."""
    for known in EVALUATED_CLASSES:
        if known.lower() == name.lower():
            return known
    return None


def _ascii_bytes(types: np.ndarray) -> np.ndarray | None:
    """(N, 16) uint8 characters, zero-padded; None unless every name is ASCII, <= 14 long."""
    width = types.dtype.itemsize // 4
    if types.dtype.kind != "U" or width > 14:
        return None
    points = types.view(np.uint32).reshape(len(types), width)
    if points.size and points.max() > 127:
        return None
    chars = np.zeros((len(types), 16), np.uint8)
    chars[:, :width] = points
    return chars


def _lookup(chars: np.ndarray, names: list[str]) -> np.ndarray:
    """Code of each row's name in ``names`` (OTHER if absent), comparing 16 bytes as two
    integers: a few integer operations per row instead of a string comparison."""
    keys = chars.view(np.uint64)  # (N, 2)
    known = _ascii_bytes(np.array(names, dtype="<U14")).view(np.uint64)
    order = np.argsort(known[:, 0])  # the first 8 characters already tell them apart
    pos = np.searchsorted(known[order, 0], keys[:, 0]).clip(0, len(names) - 1)
    code = order[pos]
    found = (known[code] == keys).all(1)
    return np.where(found, code, OTHER)


def type_codes(types: np.ndarray) -> np.ndarray:
    """Integer code per KITTI type string, case-insensitive (devkit: ``strcasecmp``).

    Only names not already in KITTI's spelling are case-folded.
    """
    types = np.asarray(types)
    chars = _ascii_bytes(types)
    if chars is None:
        lookup = {name.lower(): code for name, code in TYPE_CODE.items()}
        return np.array([lookup.get(str(t).lower(), OTHER) for t in types.tolist()], np.int64)
    codes = _lookup(chars, list(TYPE_NAMES))
    odd = np.flatnonzero(codes == OTHER)
    if len(odd):
        folded = chars[odd]
        folded += 32 * ((folded >= 65) & (folded <= 90)).astype(np.uint8)  # ASCII A-Z -> a-z
        codes[odd] = _lookup(folded, [name.lower() for name in TYPE_NAMES])
    return codes


def gt_states(code: np.ndarray, height: np.ndarray, truncated: np.ndarray,
              occluded: np.ndarray, cls: str, difficulty: int, legacy: bool) -> np.ndarray:
    """devkit cleanData for ground truth: 0 counted, 1 ignored (absorbs), -1 skipped.

    ``height`` is y2 - y1 (float, not rounded).
    Counted: the class itself passing the difficulty test. Ignored: the neighbour class, or
    the class failing the test (height <= min height, `<` under the pre-2017 rules; occlusion
    or truncation above the limit). Everything else, DontCare included, is skipped.
    (Copies of evaluate_object.cpp in circulation differ on `<=` vs `<` here; `<=` is the
    spec's current rule. The golden files cannot tell: none of their boxes is exactly 25 or
    40 px tall.)
    """
    too_small = height < MIN_HEIGHT[difficulty] if legacy else height <= MIN_HEIGHT[difficulty]
    hard = ((occluded > MAX_OCCLUSION[difficulty]) | (truncated > MAX_TRUNCATION[difficulty])
            | too_small)
    same = code == TYPE_CODE[cls]
    neighbour = NEIGHBOUR[cls]
    near = code == TYPE_CODE[neighbour] if neighbour else np.zeros(len(code), bool)
    state = np.full(len(code), -1, np.int8)
    state[near | (same & hard)] = 1
    state[same & ~hard] = 0
    return state


def det_states(code: np.ndarray, height: np.ndarray, cls: str, difficulty: int,
               legacy: bool) -> np.ndarray:
    """devkit cleanData for detections: 0 counted, 1 ignored (too small), -1 skipped.

    devkit: the height is cast to int before the min-height test, and that test comes first
    whatever the class (so a small box of another class is "ignored", not skipped). The
    pre-2017 rules had no height test. Neighbour classes are never accepted here.
    ``height`` is the devkit's integer height, ``trunc(|y1 - y2|)``.
    """
    state = np.where(code == TYPE_CODE[cls], 0, -1).astype(np.int8)
    if not legacy:
        state[height < MIN_HEIGHT[difficulty]] = 1
    return state


def score_thresholds(tp_scores: np.ndarray, n_gt: int) -> np.ndarray:
    """devkit getThresholds: at most one score per TP, one per 1/40 recall step (descending).

    Walking the sorted TP scores, the devkit skips a score while the next TP's recall is
    closer to the current recall target than this one's. That skip test is monotone in the
    position, so each of the <= 41 targets is found by bisection instead of a walk over
    every TP; the arithmetic is the devkit's, in the same float order.
    """
    v = np.sort(np.asarray(tp_scores, np.float64))[::-1]
    n = len(v)
    taken: list[int] = []
    current_recall = 0.0
    step = 1.0 / (N_SAMPLE_PTS - 1.0)
    start = 0
    while start < n:
        lo, hi = start, n - 1  # position n-1 is always taken
        while lo < hi:
            mid = (lo + hi) // 2
            l_recall = (mid + 1) / n_gt
            r_recall = (mid + 2) / n_gt
            if (r_recall - current_recall) < (current_recall - l_recall):
                lo = mid + 1
            else:
                hi = mid
        taken.append(lo)
        current_recall += step
        start = lo + 1
    return v[np.array(taken, np.int64)] if taken else np.zeros(0)


def interpolated_precision(tp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """devkit: precision per threshold, then ``max_element`` over it and everything after.

    Positions past the last threshold stay 0. A threshold with no TP and no FP gives 0/0 =
    NaN in the devkit, and ``std::max_element`` keeps a leading NaN (and skips later ones):
    mirrored here so that even such degenerate inputs agree.
    """
    precision = np.zeros(N_SAMPLE_PTS)
    n = len(tp)
    with np.errstate(invalid="ignore", divide="ignore"):
        raw = tp / (tp + fp).astype(np.float64)
    precision[:n] = raw
    running = np.fmax.accumulate(precision[::-1])[::-1]
    precision[:n] = np.where(np.isnan(raw), np.nan, running[:n])
    return precision


def ap_r40(precision: np.ndarray) -> float:
    """AP|R40 (KITTI's official number since Oct 2019): mean of precision[1..40], percent."""
    return float(precision[1:].sum() / 40 * 100)


def ap_r11(precision: np.ndarray) -> float:
    """AP|R11 (older papers): mean of precision[0, 4, ..., 40] (recall 0 included), percent."""
    return float(precision[0::4].sum() / 11 * 100)
