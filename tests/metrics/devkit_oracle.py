"""A plain, loop-for-loop port of the KITTI devkit's 2D evaluation (``evaluate_object.cpp``).

This is the test oracle for ``roadsight.metrics.kitti_object``: it is written to mirror the
C++ structure (``cleanData``, ``computeStatistics``, ``getThresholds``, ``eval_class``) line by
line, with no cleverness, so that the fast vectorised evaluator can be checked against it on
random inputs. It is deliberately slow. Rules: ``/work/shared/specs/kitti-object-eval.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

CLASS_NAMES = ("Car", "Pedestrian", "Cyclist")
MAX_OCCLUSION = (0, 1, 2)
MAX_TRUNCATION = (0.15, 0.3, 0.5)
MIN_HEIGHT = (40, 25, 25)
N_SAMPLE_PTS = 41
MIN_OVERLAP = {"Car": 0.7, "Pedestrian": 0.5, "Cyclist": 0.5}
NO_DETECTION = -10000000.0
DIFFICULTIES = ("easy", "moderate", "hard")


@dataclass
class Box:
    type: str
    x1: float
    y1: float
    x2: float
    y2: float


@dataclass
class Groundtruth:
    box: Box
    truncation: float
    occlusion: int


@dataclass
class Detection:
    box: Box
    thresh: float


@dataclass
class PrData:
    tp: int = 0
    fp: int = 0
    fn: int = 0
    v: list[float] = field(default_factory=list)


def image_box_overlap(a: Box, b: Box, criterion: int = -1) -> float:
    x1 = max(a.x1, b.x1)
    y1 = max(a.y1, b.y1)
    x2 = min(a.x2, b.x2)
    y2 = min(a.y2, b.y2)
    w = x2 - x1
    h = y2 - y1
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    a_area = (a.x2 - a.x1) * (a.y2 - a.y1)
    b_area = (b.x2 - b.x1) * (b.y2 - b.y1)
    if criterion == -1:
        return inter / (a_area + b_area - inter)
    if criterion == 0:
        return inter / a_area
    return inter / b_area


def to_groundtruth(labels) -> list[Groundtruth]:
    """One frame of ``ObjectLabels`` (or anything with the same columns) as devkit records."""
    return [
        Groundtruth(Box(str(labels.type[i]), *map(float, labels.bbox[i])),
                    float(labels.truncated[i]), int(labels.occluded[i]))
        for i in range(len(labels.type))
    ]


def to_detections(labels) -> list[Detection]:
    return [
        Detection(Box(str(labels.type[i]), *map(float, labels.bbox[i])), float(labels.score[i]))
        for i in range(len(labels.type))
    ]


def clean_data(current_class, gt, det, difficulty, legacy):
    ignored_gt, ignored_det, dc = [], [], []
    n_gt = 0
    for g in gt:
        height = g.box.y2 - g.box.y1
        if g.box.type.lower() == current_class.lower():
            valid_class = 1
        elif current_class == "Pedestrian" and g.box.type.lower() == "person_sitting":  # noqa: SIM114 (the C++ has two branches)
            valid_class = 0
        elif current_class == "Car" and g.box.type.lower() == "van":
            valid_class = 0
        else:
            valid_class = -1
        too_small = (height < MIN_HEIGHT[difficulty]) if legacy else (
            height <= MIN_HEIGHT[difficulty])
        ignore = (g.occlusion > MAX_OCCLUSION[difficulty]
                  or g.truncation > MAX_TRUNCATION[difficulty] or too_small)
        if valid_class == 1 and not ignore:
            ignored_gt.append(0)
            n_gt += 1
        elif valid_class == 0 or (ignore and valid_class == 1):
            ignored_gt.append(1)
        else:
            ignored_gt.append(-1)
    for g in gt:
        if g.box.type.lower() == "dontcare":
            dc.append(g)
    for d in det:
        valid_class = 1 if d.box.type.lower() == current_class.lower() else -1
        height = int(abs(d.box.y1 - d.box.y2))
        if not legacy and height < MIN_HEIGHT[difficulty]:
            ignored_det.append(1)
        elif valid_class == 1:
            ignored_det.append(0)
        else:
            ignored_det.append(-1)
    return ignored_gt, dc, ignored_det, n_gt


def compute_statistics(current_class, gt, det, dc, ignored_gt, ignored_det, compute_fp,
                       thresh=0.0) -> PrData:
    stat = PrData()
    min_overlap = MIN_OVERLAP[current_class]
    assigned_detection = [False] * len(det)
    ignored_threshold = [False] * len(det)
    if compute_fp:
        for i in range(len(det)):
            if det[i].thresh < thresh:
                ignored_threshold[i] = True
    for i in range(len(gt)):
        if ignored_gt[i] == -1:
            continue
        det_idx = -1
        valid_detection = NO_DETECTION
        max_overlap = 0.0
        assigned_ignored_det = False
        for j in range(len(det)):
            if ignored_det[j] == -1:
                continue
            if assigned_detection[j]:
                continue
            if ignored_threshold[j]:
                continue
            overlap = image_box_overlap(det[j].box, gt[i].box, -1)
            if (not compute_fp and overlap > min_overlap
                    and det[j].thresh > valid_detection):
                det_idx = j
                valid_detection = det[j].thresh
            elif (compute_fp and overlap > min_overlap
                  and (overlap > max_overlap or assigned_ignored_det) and ignored_det[j] == 0):
                max_overlap = overlap
                det_idx = j
                valid_detection = 1
                assigned_ignored_det = False
            elif (compute_fp and overlap > min_overlap and valid_detection == NO_DETECTION
                  and ignored_det[j] == 1):
                det_idx = j
                valid_detection = 1
                assigned_ignored_det = True
        if valid_detection == NO_DETECTION and ignored_gt[i] == 0:
            stat.fn += 1
        elif valid_detection != NO_DETECTION and (ignored_gt[i] == 1 or ignored_det[det_idx] == 1):
            assigned_detection[det_idx] = True
        elif valid_detection != NO_DETECTION:
            stat.tp += 1
            stat.v.append(det[det_idx].thresh)
            assigned_detection[det_idx] = True
    if compute_fp:
        for i in range(len(det)):
            if not (assigned_detection[i] or ignored_det[i] == -1 or ignored_det[i] == 1
                    or ignored_threshold[i]):
                stat.fp += 1
        nstuff = 0
        for i in range(len(dc)):
            for j in range(len(det)):
                if assigned_detection[j]:
                    continue
                if ignored_det[j] == -1 or ignored_det[j] == 1:
                    continue
                if ignored_threshold[j]:
                    continue
                overlap = image_box_overlap(det[j].box, dc[i].box, 0)
                if overlap > min_overlap:
                    assigned_detection[j] = True
                    nstuff += 1
        stat.fp -= nstuff
    return stat


def get_thresholds(v: list[float], n_groundtruth: float) -> list[float]:
    t = []
    v = sorted(v, reverse=True)
    current_recall = 0.0
    for i in range(len(v)):
        l_recall = (i + 1) / n_groundtruth
        r_recall = (i + 2) / n_groundtruth if i < len(v) - 1 else l_recall
        if (r_recall - current_recall) < (current_recall - l_recall) and i < len(v) - 1:
            continue
        t.append(v[i])
        current_recall += 1.0 / (N_SAMPLE_PTS - 1.0)
    return t


def _max_element(values: list[float]) -> float:
    """std::max_element: keeps the first element unless a later one compares greater."""
    largest = values[0]
    for x in values[1:]:
        if largest < x:
            largest = x
    return largest


def eval_class(current_class, groundtruth, detections, difficulty, legacy):
    n_gt = 0
    v = []
    ignored_gt, ignored_det, dontcare = [], [], []
    for i in range(len(groundtruth)):
        i_gt, dc, i_det, n = clean_data(current_class, groundtruth[i], detections[i],
                                        difficulty, legacy)
        n_gt += n
        ignored_gt.append(i_gt)
        ignored_det.append(i_det)
        dontcare.append(dc)
        pr_tmp = compute_statistics(current_class, groundtruth[i], detections[i], dc, i_gt,
                                    i_det, False)
        v.extend(pr_tmp.v)
    thresholds = get_thresholds(v, float(n_gt))
    pr = [PrData() for _ in thresholds]
    for i in range(len(groundtruth)):
        for t in range(len(thresholds)):
            tmp = compute_statistics(current_class, groundtruth[i], detections[i], dontcare[i],
                                     ignored_gt[i], ignored_det[i], True, thresholds[t])
            pr[t].tp += tmp.tp
            pr[t].fp += tmp.fp
            pr[t].fn += tmp.fn
    precision = [0.0] * N_SAMPLE_PTS
    for i in range(len(thresholds)):
        total = pr[i].tp + pr[i].fp
        precision[i] = pr[i].tp / total if total else float("nan")
    for i in range(len(thresholds)):
        precision[i] = _max_element(precision[i:])
    return {
        "precision": precision,
        "thresholds": thresholds,
        "tp": [p.tp for p in pr],
        "fp": [p.fp for p in pr],
        "fn": [p.fn for p in pr],
        "n_gt": n_gt,
        "ap_r40": sum(precision[1:]) / 40 * 100,
        "ap_r11": sum(precision[0::4]) / 11 * 100,
    }


def evaluate(gt_frames, det_frames, classes=CLASS_NAMES, legacy=False) -> dict:
    """``{class: {difficulty: {...}}}`` for every requested class the devkit would evaluate."""
    groundtruth = [to_groundtruth(f) for f in gt_frames]
    detections = [to_detections(f) for f in det_frames]
    out = {}
    for current_class in classes:
        evaluated = any(d.box.type.lower() == current_class.lower() and d.box.x1 >= 0
                        for frame in detections for d in frame)
        if not evaluated:
            continue
        out[current_class] = {
            name: eval_class(current_class, groundtruth, detections, k, legacy)
            for k, name in enumerate(DIFFICULTIES)
        }
    return out
