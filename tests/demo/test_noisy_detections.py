from __future__ import annotations

import numpy as np

from roadsight.demo.noisy_detections import noisy_detections
from roadsight.formats.kitti_object import ObjectLabels


def _labels(n, height, occluded=0):
    rows = [["Car", 0.0, occluded, -1.0, 100.0, 100.0, 100.0 + 1.8 * height, 100.0 + height,
             1.5, 1.6, 3.9, 1.0, 1.7, 20.0, 0.0] for _ in range(n)]
    return ObjectLabels.from_rows(rows)


def _recall(labels, seed=0):
    rng = np.random.default_rng(seed)
    found = sum(int(np.sum(noisy_detections(labels, rng, (1242, 375),
                                            false_positives=0.0).score >= 0)) for _ in range(20))
    return found / (20 * len(labels))


def test_small_and_occluded_objects_are_missed_more_often():
    assert _recall(_labels(50, 120)) > _recall(_labels(50, 22)) + 0.2
    assert _recall(_labels(50, 120)) > _recall(_labels(50, 120, occluded=2))


def test_results_are_reproducible_and_inside_the_image():
    labels = _labels(30, 60)
    a = noisy_detections(labels, np.random.default_rng(1), (400, 300))
    b = noisy_detections(labels, np.random.default_rng(1), (400, 300))
    assert a == b
    assert a.score is not None and len(a) > 0
    assert np.all(a.bbox[:, [0, 2]] <= 399) and np.all(a.bbox[:, [1, 3]] <= 299)
    assert np.all(a.bbox[:, 2] >= a.bbox[:, 0]) and np.all(a.bbox[:, 3] >= a.bbox[:, 1])
