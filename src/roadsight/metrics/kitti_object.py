"""The official KITTI 2D object evaluation (AP|R40 and AP|R11), numpy only.

Reproduces the devkit's ``evaluate_object.cpp`` (2D part, rules current since 2017; pre-2017
rules with ``legacy_devkit=True``) number for number: rule by rule in
``kitti_object_rules.py``, all frames stacked and paired in ``kitti_object_batch.py``, the
greedy matching vectorised over frames in ``kitti_object_match.py``. Files are read with
``roadsight.formats.kitti_object``.

Frames: a frame in the ground truth without a result file is an image with no detections; a
result file for a frame that has no ground truth is an error.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from roadsight.core.errors import RoadsightError
from roadsight.metrics.kitti_object_batch import (
    FrameBatch,
    batch_frames,
    batch_stacked,
    dontcare_overlap,
    loose_pairs,
    may_absorb,
)
from roadsight.metrics.kitti_object_match import CellCounts, class_view, evaluate_cell
from roadsight.metrics.kitti_object_result import CellResult, KittiObjectResult
from roadsight.metrics.kitti_object_rules import (
    DIFFICULTIES,
    EVALUATED_CLASSES,
    N_SAMPLE_PTS,
    TYPE_CODE,
    ap_r11,
    ap_r40,
    canonical_class,
    interpolated_precision,
)

if TYPE_CHECKING:
    from roadsight.formats.kitti_object import ObjectLabels

__all__ = ["CellResult", "KittiObjectResult", "evaluate_arrays", "evaluate_batch",
           "evaluate_frames", "evaluate_kitti_object", "label_dir_of"]

DEFAULT_CLASSES = EVALUATED_CLASSES


def _requested(classes: Iterable[str] | str) -> tuple[str, ...]:
    if isinstance(classes, str):  # "Car,Pedestrian" as on the command line
        classes = [name.strip() for name in classes.split(",") if name.strip()]
    out: list[str] = []
    for name in classes:
        known = canonical_class(name)
        if known is None:
            raise RoadsightError(f"class {name!r} is not evaluated by the KITTI 2D devkit; "
                                 f"choose from {', '.join(EVALUATED_CLASSES)}")
        if known not in out:
            out.append(known)
    if not out:
        raise RoadsightError("no class to evaluate")
    return tuple(out)


def _cell_result(counts: CellCounts) -> CellResult:
    precision = interpolated_precision(counts.tp, counts.fp)
    recall = np.zeros(N_SAMPLE_PTS)
    n = len(counts.thresholds)
    with np.errstate(invalid="ignore", divide="ignore"):
        reached = counts.tp / (counts.tp + counts.fn).astype(np.float64)
    recall[:n] = np.nan_to_num(reached, nan=0.0)
    if n:
        f1 = 2 * counts.tp / np.maximum(2 * counts.tp + counts.fp + counts.fn, 1)
        best = int(np.argmax(f1))
        tp, fp, fn = int(counts.tp[best]), int(counts.fp[best]), int(counts.fn[best])
        score: float | None = float(counts.thresholds[best])
    else:
        (tp, fp, fn), score = counts.all_kept, None
    return CellResult(ap_r40(precision), ap_r11(precision), precision, recall,
                      counts.thresholds, counts.n_gt, tp, fp, fn, score)


def evaluate_arrays(gt: Sequence[ObjectLabels], det: Sequence[ObjectLabels],
                    classes: Iterable[str] = DEFAULT_CLASSES,
                    legacy_devkit: bool = False) -> KittiObjectResult:
    """Evaluate in memory: ``gt[i]`` and ``det[i]`` are the labels and detections of frame i.

    ``legacy_devkit`` switches to the pre-2017 rules (GT height ``<`` instead of ``<=`` the
    minimum, no detection height filter), which SqueezeDet's published numbers used.
    """
    if len(gt) != len(det):
        raise RoadsightError(f"{len(gt)} ground-truth frames but {len(det)} detection frames")
    if any(frame.score is None for frame in det):
        raise RoadsightError("detections need scores (result files have 16 fields)")
    return evaluate_batch(batch_frames(gt, det), classes, legacy_devkit)


def evaluate_batch(batch: FrameBatch, classes: Iterable[str] = DEFAULT_CLASSES,
                   legacy_devkit: bool = False) -> KittiObjectResult:
    """The devkit's ``eval_class`` for every requested class and difficulty."""
    requested = _requested(classes)
    candidates = np.isin(batch.det_code, [TYPE_CODE[c] for c in EVALUATED_CLASSES])
    pairs = loose_pairs(batch, np.flatnonzero(may_absorb(batch, candidates, legacy_devkit)))
    inside = dontcare_overlap(batch, np.flatnonzero(candidates))
    results: dict[str, dict[str, CellResult]] = {}
    for cls in requested:
        # devkit loadDetections: a class is evaluated only if detected once with x1 >= 0.
        if not ((batch.det_code == TYPE_CODE[cls]) & (batch.det_box[:, 0] >= 0)).any():
            continue
        view = class_view(batch, cls, legacy_devkit, pairs, inside)
        results[cls] = {
            name: _cell_result(evaluate_cell(view, cls, k, legacy_devkit))
            for k, name in enumerate(DIFFICULTIES)
        }
    return KittiObjectResult(results, requested, batch.n_frames, legacy_devkit)


def _txt_stems(folder: Path) -> list[str]:
    return sorted(name[:-4] for name in os.listdir(folder) if name.endswith(".txt"))


def _paths(folder: Path, frame_ids: Iterable[str]) -> list[str]:
    # Plain strings: building 7000 Path objects costs more than reading the files' names.
    base = os.fspath(folder)
    return [os.path.join(base, f"{frame_id}.txt") for frame_id in frame_ids]


def label_dir_of(gt_dir: str | Path) -> Path:
    """A ``label_2`` folder, or a KITTI root holding ``training/label_2`` (or ``label_2``)."""
    path = Path(gt_dir)
    if not path.is_dir():
        raise RoadsightError(f"{path}: ground-truth folder not found")
    for candidate in (path / "training" / "label_2", path / "label_2"):
        if candidate.is_dir():
            return candidate
    return path


def _frame_ids(label_dir: Path,
               frames: Iterable[str | int] | None) -> tuple[list[str], list[str]]:
    """(ids to evaluate, ids that have ground truth); an int id means KITTI's NNNNNN name."""
    have = _txt_stems(label_dir)
    if frames is None:
        ids = have
    else:
        ids = [f"{f:06d}" if isinstance(f, int) else str(f) for f in frames]
        if not ids:
            raise RoadsightError("no frames to evaluate: the list of frames is empty")
        if len(set(ids)) != len(ids):
            raise RoadsightError("a frame is listed twice in the frames to evaluate")
        missing = sorted(set(ids) - set(have))
        if missing:
            raise RoadsightError(f"{label_dir / (missing[0] + '.txt')}: no ground truth for "
                                 f"frame {missing[0]}" + _more(missing))
    if not ids:
        raise RoadsightError(f"{label_dir}: no ground-truth label files (*.txt) to evaluate")
    return ids, have


def _more(items: list[str]) -> str:
    return f" (and {len(items) - 1} more)" if len(items) > 1 else ""


def _results_for(det_dir: str | Path, ids: Sequence[str],
                 known: Iterable[str]) -> tuple[ObjectLabels, np.ndarray]:
    """The result rows of the frames ``ids`` (stacked) and the frame index of each row.

    A frame without a result file has no detections; a result file whose frame is not in
    ``known`` (the frames that have ground truth) is an error.
    """
    from roadsight.formats.kitti_object import read_results_stacked

    det_path = Path(det_dir)
    if not det_path.is_dir():
        raise RoadsightError(f"{det_path}: result folder not found")
    present = set(_txt_stems(det_path))
    stray = sorted(present - set(known))
    if stray:
        raise RoadsightError(f"{det_path / (stray[0] + '.txt')}: result file for a frame that "
                             "has no ground truth" + _more(stray))
    with_det = [k for k, frame_id in enumerate(ids) if frame_id in present]
    det = read_results_stacked(_paths(det_path, (ids[k] for k in with_det)))
    return det.labels, np.repeat(np.array(with_det, np.int64), np.diff(det.offsets))


def evaluate_kitti_object(gt_dir: str | Path, det_dir: str | Path,
                          frames: Iterable[str | int] | None = None,
                          classes: Iterable[str] = DEFAULT_CLASSES,
                          legacy_devkit: bool = False) -> KittiObjectResult:
    """Evaluate KITTI result files against ``label_2`` files, as the official devkit does.

    ``gt_dir`` is a ``label_2`` folder or a KITTI root. A ground-truth frame without a result
    file is an image with no detections; a result file for a frame without ground truth is
    an error (the results belong to another data set). ``frames`` restricts the evaluation
    to those ids (a split); result files of other frames that have ground truth are unused.
    """
    from roadsight.formats.kitti_object import read_labels_stacked

    label_dir = label_dir_of(gt_dir)
    ids, have = _frame_ids(label_dir, frames)
    det, det_frame = _results_for(det_dir, ids, have)
    gt = read_labels_stacked(_paths(label_dir, ids))
    batch = batch_stacked(gt.labels, gt.frame_of_row(), det, det_frame, len(ids))
    return evaluate_batch(batch, classes, legacy_devkit)


def evaluate_frames(frames: Sequence[tuple[str, ObjectLabels]], det_dir: str | Path,
                    classes: Iterable[str] = DEFAULT_CLASSES,
                    legacy_devkit: bool = False) -> KittiObjectResult:
    """Evaluate result files against ground truth from any frame source.

    ``frames`` are ``(frame id, labels)`` pairs, e.g. the frames of KITTI tracking sequences
    as object labels; ``det_dir`` holds one ``<frame id>.txt`` result file per frame, with
    the same missing / stray rules as :func:`evaluate_kitti_object`.
    """
    from roadsight.formats.kitti_object import ObjectLabels

    ids = [frame_id for frame_id, _ in frames]
    if len(set(ids)) != len(ids):
        raise RoadsightError("a frame id appears twice in the ground truth")
    det, det_frame = _results_for(det_dir, ids, ids)
    gt = ObjectLabels.concat([labels for _, labels in frames])
    gt_frame = np.repeat(np.arange(len(frames)), [len(labels) for _, labels in frames])
    return evaluate_batch(batch_stacked(gt, gt_frame, det, det_frame, len(frames)), classes,
                          legacy_devkit)
