"""Error gallery: each confident mistake lands in exactly one kind."""

from __future__ import annotations

import numpy as np

from roadsight.detect.gallery import find_errors, write_gallery
from roadsight.formats.kitti_object import ObjectLabels


def gt_row(kind, box):
    return (kind, 0.0, 0, -10, *box, -1, -1, -1, -1000, -1000, -1000, -10)


def det_row(kind, box, score):
    return (*gt_row(kind, box), score)


GT = ObjectLabels.from_rows([
    gt_row("Car", (0, 0, 100, 50)),          # found exactly
    gt_row("Car", (200, 0, 300, 50)),        # only a poor box on it -> poor + missed
    gt_row("Car", (400, 0, 500, 50)),        # nothing on it -> missed
    gt_row("Pedestrian", (600, 0, 640, 80)),  # a Car detection on it -> confusion
    gt_row("DontCare", (700, 0, 800, 60)),
])
DET = ObjectLabels.from_rows([
    det_row("Car", (0, 0, 100, 50), 0.9),
    det_row("Car", (230, 0, 330, 50), 0.8),   # IoU 0.54 with the second car
    det_row("Car", (600, 0, 640, 80), 0.7),
    det_row("Car", (900, 0, 960, 40), 0.95),  # nowhere near anything: false positive
    det_row("Car", (710, 5, 790, 55), 0.99),  # inside DontCare: not an error
    det_row("Car", (1000, 0, 1060, 40), 0.1),  # below the operating threshold: ignored
], with_score=True)


def test_every_error_kind_is_found_once() -> None:
    kinds = sorted(c.kind for c in find_errors([GT], [DET], "Car", 0.5))
    assert kinds == ["confusion", "false_positive", "missed", "missed", "poor_localization"]


def test_gallery_draws_files_and_counts(tmp_path) -> None:
    counts = write_gallery(tmp_path, [GT], [DET], lambda i: np.zeros((100, 1100, 3), np.uint8),
                           {"Car": 0.5})
    assert counts["Car"] == {"false_positive": 1, "poor_localization": 1, "confusion": 1,
                             "missed": 2}
    assert len(list((tmp_path / "Car").glob("*.png"))) == 5


def test_a_class_with_ground_truth_but_no_detection_gets_a_gallery_of_misses(tmp_path) -> None:
    from roadsight.detect.gallery import gallery_thresholds
    from roadsight.metrics.kitti_object import evaluate_arrays

    # every detection is a Car: the devkit does not evaluate Pedestrian at all
    result = evaluate_arrays([GT], [DET], ["Car", "Pedestrian", "Cyclist"])
    assert "Pedestrian" not in result.classes
    thresholds = gallery_thresholds(result, ["Car", "Pedestrian", "Cyclist"], [GT])
    # Cyclist has neither ground truth nor detections: nothing to draw
    assert sorted(thresholds) == ["Car", "Pedestrian"]
    assert thresholds["Car"] == result.classes["Car"]["moderate"].score_threshold
    assert thresholds["Pedestrian"] == 0.5
    counts = write_gallery(tmp_path, [GT], [DET], lambda i: np.zeros((100, 1100, 3), np.uint8),
                           thresholds)
    assert counts["Pedestrian"] == {"false_positive": 0, "poor_localization": 0,
                                    "confusion": 0, "missed": 1}
    assert [p.name for p in (tmp_path / "Pedestrian").glob("*.png")] == ["missed_00.png"]
