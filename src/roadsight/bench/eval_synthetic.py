"""A KITTI-val-sized evaluation set made up on the spot: label files and noisy result files.

Only the statistics matter for timing the evaluator, not realism of the scenes: KITTI's
val split size (3769 frames, ~25k objects with DontCare), its class mix, box sizes from far
to near, truncation and occlusion levels, and detections that exercise every rule (jittered
true positives, duplicates, misses, Van/Car confusion, false positives, some inside DontCare
regions, boxes below the minimum heights, tied scores).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

IMAGE_W, IMAGE_H = 1242.0, 375.0
KITTI_VAL_FRAMES = 3769
# KITTI training's class shares (DontCare included), rounded.
CLASS_SHARE = {"Car": 0.56, "Van": 0.06, "Truck": 0.02, "Pedestrian": 0.11,
               "Person_sitting": 0.01, "Cyclist": 0.04, "Tram": 0.01, "Misc": 0.02,
               "DontCare": 0.17}
ASPECT = {"Car": 1.6, "Van": 1.5, "Truck": 1.4, "Pedestrian": 0.4, "Person_sitting": 0.7,
          "Cyclist": 0.6, "Tram": 2.5, "Misc": 1.0, "DontCare": 2.0}
CONFUSION = {"Van": "Car", "Person_sitting": "Pedestrian"}
DETECTED = ("Car", "Pedestrian", "Cyclist")


def _boxes(rng: np.random.Generator, aspect: np.ndarray) -> np.ndarray:
    height = np.clip(rng.lognormal(np.log(45.0), 0.6, len(aspect)), 12.0, 300.0)
    width = height * aspect * rng.uniform(0.8, 1.25, len(aspect))
    x1 = rng.uniform(-0.1 * width, IMAGE_W - 0.9 * width)
    y1 = np.clip(IMAGE_H * 0.45 - height * rng.uniform(0.3, 0.7, len(aspect)), 0, None)
    return np.column_stack([x1, y1, x1 + width, y1 + height]).clip(0, [IMAGE_W, IMAGE_H] * 2)


def _rows(types: np.ndarray, boxes: np.ndarray, truncated: np.ndarray, occluded: np.ndarray,
          score: np.ndarray | None) -> list[str]:
    out = []
    tail = "" if score is None else " {:.4f}"
    for k in range(len(types)):
        x1, y1, x2, y2 = boxes[k]
        if types[k] == "DontCare" or score is not None:
            head = f"{types[k]} -1 -1 -10"
            body = " -1 -1 -1 -1000 -1000 -1000 -10"
        else:
            head = f"{types[k]} {truncated[k]:.2f} {occluded[k]} -1.57"
            body = " 1.50 1.60 3.90 1.00 1.50 20.00 -1.57"
        line = f"{head} {x1:.2f} {y1:.2f} {x2:.2f} {y2:.2f}{body}"
        out.append(line + (tail.format(score[k]) if score is not None else ""))
    return out


def _jitter(rng: np.random.Generator, boxes: np.ndarray, scale: float) -> np.ndarray:
    size = np.tile(boxes[:, 2:] - boxes[:, :2], (1, 2))  # (N, 4): w h w h
    moved = boxes + rng.normal(0.0, scale, boxes.shape) * size
    lo = np.minimum(moved[:, :2], moved[:, 2:])
    hi = np.maximum(moved[:, :2], moved[:, 2:])
    return np.column_stack([lo, hi])


def write_eval_set(root: Path, n_frames: int = KITTI_VAL_FRAMES,
                   objects_per_frame: float = 6.7, false_positives_per_frame: float = 6.0,
                   seed: int = 0) -> tuple[Path, Path, int, int]:
    """Write ``root/label_2`` and ``root/results``; returns (label dir, result dir, n GT, n det)."""
    rng = np.random.default_rng(seed)
    label_dir, result_dir = root / "label_2", root / "results"
    label_dir.mkdir(parents=True, exist_ok=True)
    result_dir.mkdir(parents=True, exist_ok=True)
    names = np.array(list(CLASS_SHARE))
    share = np.array(list(CLASS_SHARE.values()))
    n_gt = n_det = 0
    for frame in range(n_frames):
        types = names[rng.choice(len(names), rng.poisson(objects_per_frame), p=share / share.sum())]
        boxes = _boxes(rng, np.array([ASPECT[t] for t in types]))
        truncated = np.where(rng.random(len(types)) < 0.8, 0.0, rng.uniform(0.0, 0.9, len(types)))
        occluded = rng.choice(4, len(types), p=[0.5, 0.3, 0.15, 0.05])
        gt_lines = _rows(types, boxes, truncated, occluded, None)
        # True positives: detected classes (and their confusable neighbours), jittered.
        seen = np.isin(types, [*DETECTED, *CONFUSION]) & (rng.random(len(types)) < 0.85)
        det_types = np.array([CONFUSION.get(t, t) for t in types[seen]], dtype="<U14")
        det_boxes = _jitter(rng, boxes[seen], 0.05)
        det_score = rng.beta(5, 2, len(det_types))
        duplicate = rng.random(len(det_types)) < 0.1
        fp_n = rng.poisson(false_positives_per_frame)
        fp_types = np.array(DETECTED)[rng.choice(3, fp_n, p=[0.7, 0.2, 0.1])]
        fp_boxes = _boxes(rng, np.array([ASPECT[t] for t in fp_types]))
        dontcare = boxes[types == "DontCare"]
        if len(dontcare) and fp_n:  # some false positives inside DontCare regions
            inside = rng.random(fp_n) < 0.15
            fp_boxes[inside] = _jitter(rng, dontcare[rng.integers(len(dontcare),
                                                                   size=inside.sum())], 0.03)
        all_types = np.concatenate([det_types, det_types[duplicate], fp_types])
        all_boxes = np.concatenate([det_boxes, _jitter(rng, det_boxes[duplicate], 0.08),
                                    fp_boxes]).reshape(-1, 4)
        score = np.concatenate([det_score, det_score[duplicate] * 0.7,
                                rng.beta(2, 5, fp_n)])
        score = np.where(rng.random(len(score)) < 0.05, 0.5, score)  # tied scores
        det_lines = _rows(all_types, all_boxes, truncated, occluded, score)
        name = f"{frame:06d}.txt"
        (label_dir / name).write_text("".join(f"{line}\n" for line in gt_lines))
        (result_dir / name).write_text("".join(f"{line}\n" for line in det_lines))
        n_gt += len(gt_lines)
        n_det += len(det_lines)
    return label_dir, result_dir, n_gt, n_det
