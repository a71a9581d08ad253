"""A simulated detector: noisy detections made from ground-truth labels.

Why: before a detector is trained (and in tests of the evaluator on realistic input) we need
result files whose quality depends on what makes real detection hard — small, occluded and
truncated objects are missed more often and localised worse, neighbour classes get confused,
and some false positives appear, with scores that rank good detections higher on average.
"""

from __future__ import annotations

import numpy as np

from roadsight.formats.kitti_object import ObjectLabels

# Confusions a real detector makes: a van called a car, a sitting person a pedestrian.
_CONFUSED_AS = {"Van": ("Car", 0.3), "Person_sitting": ("Pedestrian", 0.4)}
_DETECTED = ("Car", "Pedestrian", "Cyclist")


def noisy_detections(labels: ObjectLabels, rng: np.random.Generator, image_size: tuple[int, int],
                     jitter: float = 0.06, false_positives: float = 0.8) -> ObjectLabels:
    """Detections for one frame; ``image_size`` is (width, height) for false positives."""
    types, boxes, scores = [], [], []
    for kind, box, occ, trunc in zip(labels.type, labels.bbox, labels.occluded,
                                     labels.truncated, strict=True):
        kind = str(kind)
        if kind in _CONFUSED_AS:
            target, chance = _CONFUSED_AS[kind]
            if rng.random() >= chance:
                continue
            kind = target
        if kind not in _DETECTED:
            continue
        height = box[3] - box[1]
        # Hardness in [0, 1]: small, occluded, truncated objects are hard.
        hardness = np.clip(0.5 * (40.0 / max(height, 1.0)) ** 1.2 + 0.15 * max(occ, 0)
                           + 0.4 * max(trunc, 0.0), 0.0, 1.0)
        if rng.random() < 0.05 + 0.5 * hardness:
            continue
        w, h = box[2] - box[0], box[3] - box[1]
        sigma = jitter * (0.5 + hardness)
        noisy = box + rng.normal(0.0, sigma, 4) * np.array([w, h, w, h])
        types.append(kind)
        boxes.append(noisy)
        scores.append(1.0 / (1.0 + np.exp(-(2.5 - 3.0 * hardness + rng.normal(0.0, 0.8)))))
        if rng.random() < 0.05:  # a duplicate, as a detector without enough NMS makes
            types.append(kind)
            boxes.append(noisy + rng.normal(0.0, 0.1, 4) * np.array([w, h, w, h]))
            scores.append(scores[-1] * rng.uniform(0.3, 0.9))
    width, height = image_size
    for _ in range(rng.poisson(false_positives)):
        bh = rng.uniform(20, 120)
        kind = _DETECTED[rng.choice(3, p=[0.6, 0.25, 0.15])]
        bw = bh * (rng.uniform(1.0, 2.2) if kind == "Car" else rng.uniform(0.3, 0.7))
        x1, y1 = rng.uniform(0, width - bw), rng.uniform(height * 0.3, height - bh)
        types.append(kind)
        boxes.append(np.array([x1, y1, x1 + bw, y1 + bh]))
        scores.append(float(rng.uniform(0.0, 0.6)))
    return detections_from(types, boxes, scores, image_size)


def detections_from(types: list[str], boxes: list[np.ndarray], scores: list[float],
                    image_size: tuple[int, int]) -> ObjectLabels:
    """Result rows with the KITTI placeholders for the fields a 2D detector does not estimate."""
    n = len(types)
    width, height = image_size
    bbox = np.array(boxes, dtype=np.float64).reshape(n, 4)
    bbox[:, [0, 2]] = np.clip(bbox[:, [0, 2]], 0.0, width - 1.0)
    bbox[:, [1, 3]] = np.clip(bbox[:, [1, 3]], 0.0, height - 1.0)
    bbox[:, 2] = np.maximum(bbox[:, 2], bbox[:, 0])
    bbox[:, 3] = np.maximum(bbox[:, 3], bbox[:, 1])
    return ObjectLabels(
        type=np.array(types, dtype="<U14"), truncated=np.full(n, -1.0),
        occluded=np.full(n, -1, dtype=np.int64), alpha=np.full(n, -10.0), bbox=bbox,
        dimensions=np.full((n, 3), -1.0), location=np.full((n, 3), -1000.0),
        rotation_y=np.full(n, -10.0), score=np.round(np.array(scores, dtype=np.float64), 4))
