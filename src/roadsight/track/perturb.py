"""Imperfect detections made from labels: the controlled input for comparing trackers.

A tracker is judged on what a detector gets wrong, so we simulate it from ground truth:
- **misses**: ``drop_rate`` of the objects' frames are removed; ``burst_share`` of those
  removals come in bursts of ``burst_length`` consecutive frames of one object (like an
  occlusion), the rest are isolated single-frame misses;
- **jitter**: each box centre moves by N(0, ``jitter`` · size) and each side is scaled by
  exp(N(0, ``jitter``));
- **false positives**: ``false_positive_rate`` × (kept detections) extra boxes, each a real
  box size of that sequence placed at a random spot of the labelled image area, with a class
  drawn from the sequence's labels;
- **scores**: true detections score N(0.85 - 0.15 · occlusion level, 0.1) clipped to
  [0.05, 1] (occluded objects are the low-score ones ByteTrack's second stage is for); false
  positives score U(0.05, 0.75).
Every detection gets track id -1 (detections carry no identity). Deterministic in ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadsight.formats.kitti_tracking import TrackingLabels


@dataclass(frozen=True)
class PerturbConfig:
    """How imperfect the simulated detector is (defaults = the tracking acceptance test)."""

    drop_rate: float = 0.2
    burst_share: float = 0.5
    burst_length: tuple[int, int] = (3, 8)
    jitter: float = 0.05
    false_positive_rate: float = 0.1


def _dropped(frames_of_object: int, cfg: PerturbConfig, rng: np.random.Generator) -> np.ndarray:
    """Boolean mask of the frames where one object is missed (bursts + single misses)."""
    mean_burst = (cfg.burst_length[0] + cfg.burst_length[1]) / 2
    burst_rate = cfg.drop_rate * cfg.burst_share
    single_rate = cfg.drop_rate * (1 - cfg.burst_share)
    # A burst starting with probability p covers about p * mean_burst of the frames.
    start_probability = burst_rate / mean_burst
    drop = rng.random(frames_of_object) < single_rate
    for start in np.flatnonzero(rng.random(frames_of_object) < start_probability):
        length = int(rng.integers(cfg.burst_length[0], cfg.burst_length[1] + 1))
        drop[start:start + length] = True
    return drop


def perturb_sequence(labels: TrackingLabels, cfg: PerturbConfig,
                     rng: np.random.Generator) -> TrackingLabels:
    """Detections (18-field results, ids -1) for one sequence of labels."""
    objects = labels.select(labels.type != "DontCare").sorted()
    keep = np.ones(len(objects), bool)
    for track_id in np.unique(objects.track_id):
        rows = np.flatnonzero(objects.track_id == track_id)  # sorted by frame already
        keep[rows] = ~_dropped(len(rows), cfg, rng)
    kept = objects.select(keep)

    n = len(kept)
    boxes = kept.bbox.copy()
    size = np.maximum(boxes[:, 2:] - boxes[:, :2], 1.0)
    centre = (boxes[:, :2] + boxes[:, 2:]) / 2 + rng.normal(0, cfg.jitter, (n, 2)) * size
    size = size * np.exp(rng.normal(0, cfg.jitter, (n, 2)))
    boxes = np.concatenate([centre - size / 2, centre + size / 2], axis=1)
    scores = np.clip(rng.normal(0.85 - 0.15 * kept.occluded, 0.1), 0.05, 1.0)
    detections = TrackingLabels(**{**kept.__dict__, "bbox": boxes, "score": scores,
                                   "track_id": np.full(n, -1, np.int64)})

    n_false = round(cfg.false_positive_rate * n)
    if n_false == 0 or len(objects) == 0:
        return detections.sorted()
    pick = rng.integers(0, len(objects), n_false)
    fp_size = objects.bbox[pick, 2:] - objects.bbox[pick, :2]
    low, high = objects.bbox[:, :2].min(axis=0), objects.bbox[:, 2:].max(axis=0)
    corner = low + rng.random((n_false, 2)) * np.maximum(high - low - fp_size, 0.0)
    frames = rng.integers(0, int(objects.frame.max()) + 1, n_false)
    false = objects.select(pick)
    false = TrackingLabels(**{
        **false.__dict__, "frame": frames.astype(np.int64),
        "track_id": np.full(n_false, -1, np.int64),
        "bbox": np.concatenate([corner, corner + fp_size], axis=1),
        "score": rng.uniform(0.05, 0.75, n_false),
        "truncated": np.zeros(n_false, np.int64), "occluded": np.zeros(n_false, np.int64),
    })
    return TrackingLabels.concat([detections, false]).sorted()
