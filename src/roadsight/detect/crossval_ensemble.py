"""The ensemble of finished ``detect cv`` runs, scored as one run, training nothing.

Each held-out root is predicted by the models of every run that held it out, merged into one
NMS and box vote (``detect.predictor.EnsemblePredictor``), and all roots' out-of-fold result
files are scored once, as ``detect.crossval`` scores one run. Why: on a few real frames a run's
result is mostly a draw of its synthetic pretraining (two fine-tunings of one pretraining differ
far less than two pretrainings, ``docs/kitti-fewshot.md``), and this measures what averaging
several independently trained runs gives, from runs that already exist.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import RoadsightError
from roadsight.detect.crossval import (
    CLASSES,
    CrossValResult,
    object_counts,
    pooled_ground_truth,
    predict_root,
    read_cv_files,
)


def ensemble_crossval(runs: Sequence[str | Path], out: str | Path, *, name: str,
                      device: str = "cpu") -> CrossValResult:
    """Score the ensemble of ``runs`` (``detect cv`` OUT folders or their ``cv.json``), fold
    by fold, into ``out/data/`` and ``out/cv.json``. The runs must have held out the same roots
    in the same order; each fold's time is the sum of its models' (what the ensemble cost)."""
    from roadsight.metrics.kitti_object import evaluate_frames

    if len(runs) < 2:
        raise RoadsightError("an ensemble needs at least two runs")
    saved = read_cv_files(runs)
    plan = [fold["scored"] for fold in saved[0]["folds"]]
    for run, row in zip(runs[1:], saved[1:], strict=True):
        theirs = [fold["scored"] for fold in row["folds"]]
        if theirs != plan:
            raise RoadsightError(f"{run}: held out {theirs}, but {runs[0]} held out {plan}; "
                                 "an ensemble merges the models of the same folds")
    out = Path(out)
    data = out / "data"
    data.mkdir(parents=True, exist_ok=True)
    folds = []
    for k, held_out in enumerate(plan):
        models = [Path(row["folds"][k]["model"]) for row in saved]
        n = predict_root(models, Path(held_out), data, device)
        folds.append({"models": [str(m) for m in models], "scored": held_out, "frames": n,
                      "train_wall_s": round(sum(row["folds"][k]["train_wall_s"]
                                                for row in saved), 1)})
    result = evaluate_frames(pooled_ground_truth([Path(h) for h in plan]), data,
                             classes=CLASSES)
    cv = CrossValResult(name, result, object_counts(result), folds)
    atomic_write_text(out / "cv.json", json.dumps(cv.to_json_dict(), indent=1))
    return cv
