"""Detections to KITTI result rows, and KITTI evaluation of a detector on a set of frames.

The same function scores a model during training and in ``roadsight detect val``, with the
same evaluator as ``roadsight eval kitti-object`` (``metrics.kitti_object.evaluate_arrays``):
one evaluator everywhere, so training-time and stand-alone numbers cannot differ.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from roadsight.datasets.detection import DetectionFrames
from roadsight.detect.predictor import Predictor
from roadsight.formats.kitti_object import ObjectLabels


def detections_to_labels(detection: dict[str, np.ndarray], classes: Sequence[str]
                         ) -> ObjectLabels:
    """One image's ``{boxes, scores, labels}`` as KITTI result rows (2D-only placeholders)."""
    rows = [(classes[int(label) - 1], -1, -1, -10, *map(float, box), -1, -1, -1,
             -1000, -1000, -1000, -10, float(score))
            for box, score, label in zip(detection["boxes"], detection["scores"],
                                         detection["labels"], strict=True)]
    return ObjectLabels.from_rows(rows, with_score=True) if rows else ObjectLabels.empty(True)


@dataclass
class Timing:
    """Wall-clock split of a prediction run, milliseconds per image."""

    load_ms: list[float] = field(default_factory=list)
    predict_ms: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        load = float(np.mean(self.load_ms)) if self.load_ms else 0.0
        predict = float(np.mean(self.predict_ms)) if self.predict_ms else 0.0
        return {"load_ms": load, "predict_ms": predict,
                "fps": 1000.0 / predict if predict else 0.0}


def predict_frames(predictor: Predictor, frames: DetectionFrames, limit: int = 0,
                   batch_size: int = 1, progress: bool = False,
                   timing: Timing | None = None) -> list[ObjectLabels]:
    """Result rows for the first ``limit`` frames (0 = all), in frame order."""
    count = len(frames) if limit <= 0 else min(limit, len(frames))
    results: list[ObjectLabels] = []
    for start in tqdm(range(0, count, batch_size), desc="predict", disable=not progress,
                      leave=False):
        t0 = time.perf_counter()
        batch = [frames.image(i) for i in range(start, min(start + batch_size, count))]
        t1 = time.perf_counter()
        detections = predictor(batch)
        t2 = time.perf_counter()
        if timing is not None:
            timing.load_ms.append((t1 - t0) * 1000 / len(batch))
            timing.predict_ms.append((t2 - t1) * 1000 / len(batch))
        results.extend(detections_to_labels(d, predictor.classes) for d in detections)
    return results


def evaluate_predictor(predictor: Predictor, frames: DetectionFrames, limit: int = 0,
                       progress: bool = False, timing: Timing | None = None):
    """KITTI evaluation (``KittiObjectResult``) and the result rows of each frame."""
    from roadsight.metrics.kitti_object import evaluate_arrays

    results = predict_frames(predictor, frames, limit, progress=progress, timing=timing)
    gt = [frames.labels(i) for i in range(len(results))]
    classes = tuple(c for c in predictor.classes if c in ("Car", "Pedestrian", "Cyclist"))
    return evaluate_arrays(gt, results, classes=classes or tuple(predictor.classes)), results


def metrics_of(result) -> dict[str, float]:
    """Flat training-log metrics: ``map_r40``, ``map_r11`` and ``<class>_<difficulty>_r40``."""
    metrics = {"map_r40": float(result.map_r40), "map_r11": float(result.map_r11)}
    for name, cells in result.classes.items():
        for difficulty, cell in cells.items():
            metrics[f"{name.lower()}_{difficulty}_r40"] = float(cell.ap_r40)
    return metrics
