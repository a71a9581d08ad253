"""Error gallery (the document's Fig. 3.6): what a detector gets wrong, per class, drawn.

At the class's operating point (the best-F1 score threshold the evaluator found for
Moderate), each confident detection and each Moderate ground truth falls into at most one kind:
- ``false_positive``: IoU < 0.3 with every ground truth of its class and not a confusion (and
  not inside a DontCare region, which KITTI does not count either);
- ``poor_localization``: best IoU with its class between 0.3 and the class's threshold (0.7
  Car, 0.5 otherwise);
- ``confusion``: IoU ≥ 0.5 with a ground truth of another class, < 0.3 with its own;
- ``missed``: a Moderate ground truth (height ≥ 25 px, occlusion ≤ 1, truncation ≤ 0.3) that no
  confident detection of its class covers at the class's threshold.
The highest-scoring (or, for misses, largest) cases of each kind are drawn: the detection in
red, the ground truth in green.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from roadsight.detect.draw import save_png
from roadsight.formats.kitti_object import ObjectLabels
from roadsight.metrics.kitti_object_result import KittiObjectResult

KINDS = ("false_positive", "poor_localization", "confusion", "missed")
CLASS_IOU = {"Car": 0.7}
DEFAULT_IOU = 0.5


@dataclass(frozen=True)
class ErrorCase:
    """One error: the frame, the offending box, the related ground truth, a sort key."""

    kind: str
    frame: int
    box: np.ndarray
    gt_box: np.ndarray | None
    key: float


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(N, 4), (M, 4) -> (N, M)`` IoU, numpy."""
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(axis=2)
    area_a = (a[:, 2:] - a[:, :2]).prod(axis=1)
    area_b = (b[:, 2:] - b[:, :2]).prod(axis=1)
    return inter / np.maximum(area_a[:, None] + area_b[None] - inter, 1e-9)


def _inside(a: np.ndarray, regions: np.ndarray) -> np.ndarray:
    lt = np.maximum(a[:, None, :2], regions[None, :, :2])
    rb = np.minimum(a[:, None, 2:], regions[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(axis=2)
    return (inter / np.maximum((a[:, 2:] - a[:, :2]).prod(axis=1), 1e-9)[:, None]).max(
        axis=1, initial=0.0)


def _moderate(gt: ObjectLabels) -> np.ndarray:
    height = gt.bbox[:, 3] - gt.bbox[:, 1]
    return (height >= 25) & (gt.occluded <= 1) & (gt.truncated <= 0.3)


def find_errors(gt: Sequence[ObjectLabels], det: Sequence[ObjectLabels], name: str,
                score_threshold: float) -> list[ErrorCase]:
    """Every error case of class ``name`` over the frames (see the module docstring)."""
    threshold = CLASS_IOU.get(name, DEFAULT_IOU)
    cases: list[ErrorCase] = []
    for f, (g, d) in enumerate(zip(gt, det, strict=True)):
        mine_gt = g.bbox[g.type == name]
        other_gt = g.bbox[(g.type != name) & (g.type != "DontCare")]
        dontcare = g.bbox[g.type == "DontCare"]
        keep = (d.type == name) & (d.score >= score_threshold)
        boxes, scores = d.bbox[keep], d.score[keep]
        own = _iou(boxes, mine_gt).max(axis=1, initial=0.0)
        own_arg = _iou(boxes, mine_gt).argmax(axis=1) if len(mine_gt) else None
        other = _iou(boxes, other_gt)
        covered = _inside(boxes, dontcare) > threshold
        for i, (box, score) in enumerate(zip(boxes, scores, strict=True)):
            if own[i] >= threshold:
                continue
            if own[i] >= 0.3:
                cases.append(ErrorCase("poor_localization", f, box, mine_gt[own_arg[i]], score))
            elif other.shape[1] and other[i].max() >= 0.5:
                cases.append(ErrorCase("confusion", f, box, other_gt[other[i].argmax()], score))
            elif not covered[i]:
                cases.append(ErrorCase("false_positive", f, box, None, score))
        found = _iou(mine_gt, boxes).max(axis=1, initial=0.0) >= threshold
        for box in mine_gt[_moderate(g[g.type == name]) & ~found]:
            cases.append(ErrorCase("missed", f, box, box, float(box[3] - box[1])))
    return cases


def gallery_thresholds(result: KittiObjectResult, classes: Sequence[str],
                       gt: Sequence[ObjectLabels], default: float = 0.5) -> dict[str, float]:
    """The score threshold to draw each class's gallery at, for every class with ground truth.

    The devkit evaluates only classes with at least one detection, so ``result.classes`` misses
    exactly the class a user most needs to see: one the model never detects. Such a class, and
    one whose Moderate cell has no operating point, gets ``default``; with no detections every
    Moderate object is then drawn as missed. A threshold of 0.0 is a real one and is kept.
    """
    present = {name for labels in gt for name in labels.type.tolist()}
    thresholds = {}
    for name in classes:
        if name not in present and name not in result.classes:
            continue
        cell = result.classes.get(name, {}).get("moderate")
        thresholds[name] = default if cell is None or cell.score_threshold is None \
            else cell.score_threshold
    return thresholds


def write_gallery(out: str | Path, gt: Sequence[ObjectLabels], det: Sequence[ObjectLabels],
                  image_of: Callable[[int], np.ndarray], thresholds: dict[str, float],
                  per_kind: int = 6) -> dict[str, dict[str, int]]:
    """Draw the top ``per_kind`` cases of each kind per class into ``out/<class>/``; counts."""
    counts: dict[str, dict[str, int]] = {}
    for name, score_threshold in thresholds.items():
        cases = find_errors(gt, det, name, score_threshold)
        counts[name] = {kind: sum(c.kind == kind for c in cases) for kind in KINDS}
        for kind in KINDS:
            chosen = sorted((c for c in cases if c.kind == kind), key=lambda c: -c.key)
            for rank, case in enumerate(chosen[:per_kind]):
                image = Image.fromarray(image_of(case.frame))
                pen = ImageDraw.Draw(image)
                if case.gt_box is not None:
                    pen.rectangle(case.gt_box.tolist(), outline=(0, 255, 0), width=2)
                if kind != "missed":
                    pen.rectangle(case.box.tolist(), outline=(255, 0, 0), width=2)
                pen.text((4, 4), f"{name} {kind} frame {case.frame} key {case.key:.2f}",
                         fill=(255, 255, 0))
                save_png(Path(out) / name / f"{kind}_{rank:02d}.png", np.asarray(image))
    return counts
