"""Detections to KITTI result rows, and KITTI evaluation of a detector on a set of frames.

The same function scores a model during training and in ``roadsight detect val``, with the
same evaluator as ``roadsight eval kitti-object`` (``metrics.kitti_object.evaluate_arrays``):
one evaluator everywhere, so training-time and stand-alone numbers cannot differ.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from roadsight.datasets.detection import DetectionFrames
from roadsight.detect.predictor import Predictor, image_sizes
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
    """Wall-clock split of a prediction run, milliseconds per image, in Ultralytics' three
    phases (``yolo val``'s "Speed: ... preprocess, ... inference, ... postprocess per image")
    plus reading the image from disk, which Ultralytics leaves out of its line.

    ``preprocess``: resize to the network input, batch, copy to the device; ``inference``:
    the network; ``postprocess``: decode the boxes (in the graph for an ONNX export), class
    scores, per-class NMS, boxes back to image pixels. The device is synchronised between
    phases, so asynchronous CUDA work is counted in its own phase.
    """

    load_ms: list[float] = field(default_factory=list)
    preprocess_ms: list[float] = field(default_factory=list)
    inference_ms: list[float] = field(default_factory=list)
    postprocess_ms: list[float] = field(default_factory=list)

    def predict(self, predictor: Predictor, images: Sequence[np.ndarray]
                ) -> list[dict[str, np.ndarray]]:
        """``predictor(images)``, phase by phase, each phase's time recorded."""
        t0 = time.perf_counter()
        x = predictor.preprocess(images)
        predictor.synchronize()
        t1 = time.perf_counter()
        raw = predictor.infer(x)
        predictor.synchronize()
        t2 = time.perf_counter()
        detections = predictor.postprocess(raw, image_sizes(images))
        t3 = time.perf_counter()
        for phase, seconds in ((self.preprocess_ms, t1 - t0), (self.inference_ms, t2 - t1),
                               (self.postprocess_ms, t3 - t2)):
            phase.append(seconds * 1000 / len(images))
        return detections

    def summary(self) -> dict[str, float]:
        """Mean ms per image of each phase, and the frames per second of the three."""
        mean = {name: float(np.mean(values)) if values else 0.0
                for name, values in (("load_ms", self.load_ms),
                                     ("preprocess_ms", self.preprocess_ms),
                                     ("inference_ms", self.inference_ms),
                                     ("postprocess_ms", self.postprocess_ms))}
        per_image = mean["preprocess_ms"] + mean["inference_ms"] + mean["postprocess_ms"]
        return {**mean, "fps": 1000.0 / per_image if per_image else 0.0}


def speed_line(speed: dict[str, float], input_size: tuple[int, int]) -> str:
    """Ultralytics' speed line, then the FPS of the three phases and the image reading."""
    h, w = input_size
    return (f"Speed: {speed['preprocess_ms']:.1f}ms preprocess, {speed['inference_ms']:.1f}ms "
            f"inference, {speed['postprocess_ms']:.1f}ms postprocess (decode + NMS) per image "
            f"at shape (1, 3, {h}, {w}) = {speed['fps']:.1f} FPS; reading the image "
            f"{speed['load_ms']:.1f}ms")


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
        if timing is None:
            detections = predictor(batch)
        else:
            timing.load_ms.append((time.perf_counter() - t0) * 1000 / len(batch))
            detections = timing.predict(predictor, batch)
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


def write_val_json(path: str | Path, result, speed: dict[str, float], **info: Any) -> Path:
    """``detect val``'s numbers as one JSON file (written atomically): ``info`` (model, data,
    split, ...), ``speed`` (:meth:`Timing.summary`, ms per image) and ``kitti`` (the same
    dictionary as ``eval kitti-object --json``)."""
    from roadsight.core.atomic import atomic_write_text

    document = {**info, "speed": speed, "kitti": result.to_json_dict()}
    atomic_write_text(path, json.dumps(document, indent=1))
    return Path(path)
