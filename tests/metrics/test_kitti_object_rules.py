"""The devkit's 2D rules, one test per case of the spec (shared/specs/kitti-object-eval.md).

Every expected value is worked out by hand in the test's docstring or comments. With n
counted objects the interpolated precision is 1 for the first k threshold positions, so
AP|R40 = 100 * (k - 1) / 40 when position 0 is one of them, AP|R11 = 100 * ceil(k / 4) / 11.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from roadsight.core.errors import RoadsightError
from roadsight.metrics.kitti_object import evaluate_arrays
from roadsight.metrics.kitti_object_rules import interpolated_precision, score_thresholds


def _sibling(name: str):
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
        sys.modules[name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules[name])
    return sys.modules[name]


kb = _sibling("kitti_boxes")
gt, det, labels, results = kb.gt, kb.det, kb.labels, kb.results

# A 100 x 100 box and boxes of known IoU with it (same x extent, cut in height).
BOX = (0.0, 0.0, 100.0, 100.0)
IOU_08 = (0.0, 0.0, 100.0, 80.0)  # 8000 / 10000
FAR = (500.0, 0.0, 600.0, 100.0)  # touches nothing


def cell(result, cls: str, difficulty: str = "moderate"):
    return result.classes[cls][difficulty]


def test_40px_car_is_ignored_in_easy_and_counted_in_moderate():
    """Height 40.0 is not > 40 (devkit: `height <= MIN_HEIGHT` ignores): 41 such cars give
    Easy no counted GT (AP 0) and Moderate 41 perfect matches (AP|R40 100)."""
    box = (10.0, 100.0, 80.0, 140.0)
    frames = [labels(gt("Car", box)) for _ in range(41)]
    dets = [results(det("Car", box, 1.0)) for _ in range(41)]
    result = evaluate_arrays(frames, dets)
    assert cell(result, "Car", "easy").n_gt == 0
    assert cell(result, "Car", "easy").ap_r40 == 0.0
    assert cell(result, "Car", "moderate").n_gt == 41
    assert cell(result, "Car", "moderate").ap_r40 == pytest.approx(100.0)


def test_40px_car_is_counted_in_easy_under_the_pre_2017_rules():
    """Before 2017 the test was `height < MIN_HEIGHT`, so 40.0 px passes Easy."""
    box = (10.0, 100.0, 80.0, 140.0)
    result = evaluate_arrays([labels(gt("Car", box))], [results(det("Car", box, 1.0))],
                             legacy_devkit=True)
    assert cell(result, "Car", "easy").n_gt == 1
    assert result.protocol == "kitti-2d-pre2017"


def test_van_absorbs_car_detection_without_false_positive():
    """Van GT + Car detection at IoU 0.8 (score 0.9): matched to an ignored GT, so neither
    TP nor FP, and the Van is never a miss. The one Car (score 0.5) is a TP: precision 1."""
    frame = labels(gt("Van", BOX), gt("Car", FAR))
    dets = results(det("Car", IOU_08, 0.9), det("Car", FAR, 0.5))
    c = cell(evaluate_arrays([frame], [dets]), "Car")
    assert (c.n_gt, c.tp, c.fp, c.fn) == (1, 1, 0, 0)
    assert c.precision[0] == 1.0


def test_car_detection_without_the_van_is_a_false_positive():
    """Control for the test above: the same detection with no Van under it is an FP, so
    precision at the single threshold (0.5) is 1 / 2."""
    frame = labels(gt("Car", FAR))
    dets = results(det("Car", IOU_08, 0.9), det("Car", FAR, 0.5))
    c = cell(evaluate_arrays([frame], [dets]), "Car")
    assert (c.tp, c.fp, c.fn) == (1, 1, 0)
    assert c.precision[0] == 0.5


def test_person_sitting_absorbs_pedestrian_detection_without_false_positive():
    frame = labels(gt("Person_sitting", BOX), gt("Pedestrian", FAR))
    dets = results(det("Pedestrian", IOU_08, 0.9), det("Pedestrian", FAR, 0.5))
    c = cell(evaluate_arrays([frame], [dets]), "Pedestrian")
    assert (c.n_gt, c.tp, c.fp, c.fn) == (1, 1, 0, 0)
    assert c.precision[0] == 1.0


def test_cyclist_has_no_neighbour_class():
    """A Cyclist detection on a Pedestrian or Person_sitting GT is an FP: 1 TP, 2 FP."""
    frame = labels(gt("Pedestrian", BOX), gt("Person_sitting", (200.0, 0.0, 300.0, 100.0)),
                   gt("Cyclist", FAR))
    dets = results(det("Cyclist", IOU_08, 0.9), det("Cyclist", (200.0, 0.0, 300.0, 80.0), 0.9),
                   det("Cyclist", FAR, 0.5))
    c = cell(evaluate_arrays([frame], [dets]), "Cyclist")
    assert (c.n_gt, c.tp, c.fp, c.fn) == (1, 1, 2, 0)
    assert c.precision[0] == pytest.approx(1 / 3)


def test_van_is_not_a_neighbour_of_pedestrian():
    frame = labels(gt("Van", BOX), gt("Pedestrian", FAR))
    dets = results(det("Pedestrian", IOU_08, 0.9), det("Pedestrian", FAR, 0.5))
    assert cell(evaluate_arrays([frame], [dets]), "Pedestrian").fp == 1


def test_30px_detection_is_ignored_in_easy_and_an_fp_in_moderate_and_hard():
    """A 30 px Car detection (int height 30 < 40) matches nothing: ignored in Easy, an FP in
    Moderate and Hard (min height 25). The 60 px car is a TP everywhere."""
    frame = labels(gt("Car", (0.0, 0.0, 100.0, 60.0)))
    dets = results(det("Car", (0.0, 0.0, 100.0, 60.0), 0.5),
                   det("Car", (300.0, 0.0, 350.0, 30.0), 0.9))
    result = evaluate_arrays([frame], [dets])
    assert cell(result, "Car", "easy").fp == 0
    assert cell(result, "Car", "easy").precision[0] == 1.0
    assert cell(result, "Car", "moderate").fp == 1
    assert cell(result, "Car", "hard").precision[0] == 0.5


def test_30px_detection_is_an_fp_in_easy_under_the_pre_2017_rules():
    frame = labels(gt("Car", (0.0, 0.0, 100.0, 60.0)))
    dets = results(det("Car", (0.0, 0.0, 100.0, 60.0), 0.5),
                   det("Car", (300.0, 0.0, 350.0, 30.0), 0.9))
    result = evaluate_arrays([frame], [dets], legacy_devkit=True)
    assert cell(result, "Car", "easy").fp == 1


def test_detection_height_is_cast_to_int_before_the_min_height_test():
    """39.9 px -> int 39 < 40: ignored in Easy; 40.0 px: counted (an FP here)."""
    frame = labels(gt("Car", (0.0, 0.0, 100.0, 60.0)))
    just_below = results(det("Car", (0.0, 0.0, 100.0, 60.0), 0.5),
                         det("Car", (300.0, 10.0, 380.0, 49.9), 0.9))
    at_limit = results(det("Car", (0.0, 0.0, 100.0, 60.0), 0.5),
                       det("Car", (300.0, 10.0, 380.0, 50.0), 0.9))
    assert cell(evaluate_arrays([frame], [just_below]), "Car", "easy").fp == 0
    assert cell(evaluate_arrays([frame], [at_limit]), "Car", "easy").fp == 1


def test_small_detection_of_another_class_absorbs_a_ground_truth_in_easy():
    """devkit quirk: the min-height test comes before the class test, so a 39 px Pedestrian
    detection is an *ignored* detection for Car in Easy and takes the 41 px car (IoU 39/41):
    that car is then neither a TP nor a miss. The other car is a TP: 1 TP, 0 FN."""
    frame = labels(gt("Car", (0.0, 0.0, 50.0, 41.0)), gt("Car", FAR))
    dets = results(det("Pedestrian", (0.0, 0.0, 50.0, 39.0), 0.9), det("Car", FAR, 0.5))
    c = cell(evaluate_arrays([frame], [dets]), "Car", "easy")
    assert (c.n_gt, c.tp, c.fp, c.fn) == (2, 1, 0, 0)


def test_occluded_or_truncated_car_is_ignored_in_easy_and_counted_in_moderate():
    frame = labels(gt("Car", BOX, occluded=1), gt("Car", FAR, truncated=0.2))
    dets = results(det("Car", BOX, 0.9), det("Car", FAR, 0.9))
    result = evaluate_arrays([frame], [dets])
    assert cell(result, "Car", "easy").n_gt == 0
    assert cell(result, "Car", "moderate").n_gt == 2


@pytest.mark.parametrize(("kind", "shift", "is_fp"), [
    ("Car", 20.0, False),  # 80 % of the detection inside: > 0.7 -> removed
    ("Car", 40.0, True),  # 60 %: not > 0.7 -> an FP for Car
    ("Pedestrian", 40.0, False),  # 60 %: > 0.5 -> removed for Pedestrian
])
def test_detection_inside_dontcare_is_not_a_false_positive(kind, shift, is_fp):
    """DontCare suppression: intersection / detection area > the class IoU threshold."""
    frame = labels(gt("DontCare", BOX), gt(kind, FAR))
    dets = results(det(kind, (shift, 0.0, 100.0 + shift, 100.0), 0.9), det(kind, FAR, 0.5))
    c = cell(evaluate_arrays([frame], [dets]), kind)
    assert c.fp == (1 if is_fp else 0)
    assert c.precision[0] == (0.5 if is_fp else 1.0)


def test_two_detections_on_one_ground_truth_give_one_tp_and_one_fp():
    """Frame 1: GT with A (IoU 0.9, score 0.5) and B (IoU 0.8, score 0.9); frame 2: GT with
    a perfect C (0.4). Pass 1 takes B (highest score): TP scores 0.9, 0.4 -> two thresholds.
    At 0.9: B is TP, frame 2 a miss -> precision 1. At 0.4: pass 2 takes A (highest IoU),
    B is an FP, C a TP -> 2 / 3. AP|R40 = 100 * (2/3) / 40, AP|R11 = 100 / 11."""
    frames = [labels(gt("Car", BOX)), labels(gt("Car", BOX))]
    dets = [results(det("Car", (0.0, 0.0, 100.0, 90.0), 0.5), det("Car", IOU_08, 0.9)),
            results(det("Car", BOX, 0.4))]
    c = cell(evaluate_arrays(frames, dets), "Car")
    np.testing.assert_allclose(c.precision[:3], [1.0, 2 / 3, 0.0])
    assert c.ap_r40 == pytest.approx(100 * (2 / 3) / 40)
    assert c.ap_r11 == pytest.approx(100 / 11)
    assert list(c.thresholds) == [0.9, 0.4]


def test_pass_two_takes_the_highest_iou_detection():
    """Which of two detections is the TP shows through DontCare: B (IoU 0.8) lies in a
    DontCare box, A (IoU 0.9) does not. Pass 2 picks A, B is removed by the DontCare box:
    no FP. Had it picked B, A would be an FP."""
    frame = labels(gt("Car", BOX), gt("DontCare", (0.0, 0.0, 100.0, 85.0)))
    dets = results(det("Car", (0.0, 0.0, 100.0, 90.0), 0.9), det("Car", IOU_08, 0.9))
    assert cell(evaluate_arrays([frame], [dets]), "Car").fp == 0


def test_iou_of_exactly_0_7_is_not_a_car_match():
    """7000 / 10000 == 0.7 exactly, and the devkit needs IoU > 0.7: one FP, one miss."""
    frame = labels(gt("Car", BOX))
    c = cell(evaluate_arrays([frame], [results(det("Car", (0.0, 0.0, 100.0, 70.0), 0.9))]),
             "Car")
    assert (c.tp, c.fp, c.fn) == (0, 1, 1)
    assert c.ap_r11 == 0.0


def test_iou_just_above_0_7_is_a_car_match():
    frame = labels(gt("Car", BOX))
    c = cell(evaluate_arrays([frame], [results(det("Car", (0.0, 0.0, 100.0, 70.01), 0.9))]),
             "Car")
    assert (c.tp, c.fp, c.fn) == (1, 0, 0)
    assert c.ap_r11 == pytest.approx(100 / 11)


def test_class_without_detections_is_absent_and_counts_zero_in_map():
    """Only Car is detected (perfectly, 41 objects -> AP 100 in every cell): Pedestrian and
    Cyclist are not evaluated, and the mAP over 9 cells is 3 * 100 / 9."""
    box = (0.0, 0.0, 100.0, 100.0)
    frames = [labels(gt("Car", box), gt("Pedestrian", FAR)) for _ in range(41)]
    dets = [results(det("Car", box, 1.0)) for _ in range(41)]
    result = evaluate_arrays(frames, dets)
    assert set(result.classes) == {"Car"}
    assert result.not_evaluated == ("Pedestrian", "Cyclist")
    assert result.map_r40 == pytest.approx(100 / 3)
    assert "not evaluated" in result.table()
    assert set(result.to_json_dict()["classes"]) == {"Car"}


def test_class_whose_detections_all_have_negative_x1_is_not_evaluated():
    frame = labels(gt("Car", BOX))
    result = evaluate_arrays([frame], [results(det("Car", (-5.0, 0.0, 100.0, 100.0), 0.9))])
    assert "Car" not in result.classes


def test_cell_without_counted_ground_truth_is_present_with_ap_zero():
    """Only a 30 px Car: nothing counted in Easy, but the class is evaluated."""
    frame = labels(gt("Car", (0.0, 0.0, 100.0, 30.0)))
    result = evaluate_arrays([frame], [results(det("Car", (0.0, 0.0, 100.0, 30.0), 0.9))])
    easy = cell(result, "Car", "easy")
    assert (easy.n_gt, easy.ap_r40, easy.ap_r11) == (0, 0.0, 0.0)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 10, 20, 39, 40, 41, 42, 60, 100])
def test_perfect_detections_score_at_most_one_threshold_per_true_positive(n):
    """n perfect detections (all score 1): AP|R40 = 100 (n - 1) / 40 and AP|R11 =
    100 ceil(n / 4) / 11 for n <= 40, and 100 from n = 41 on."""
    box = (0.0, 0.0, 100.0, 100.0)
    c = cell(evaluate_arrays([labels(gt("Car", box))] * n, [results(det("Car", box, 1.0))] * n),
             "Car")
    if n <= 40:
        assert c.ap_r40 == pytest.approx(100 * (n - 1) / 40)
        assert c.ap_r11 == pytest.approx(100 * math.ceil(n / 4) / 11)
    else:
        assert c.ap_r40 == pytest.approx(100.0)
        assert c.ap_r11 == pytest.approx(100.0)


def test_all_detections_wrong_give_zero():
    frames = [labels(gt("Car", BOX), gt("Pedestrian", FAR))] * 3
    dets = [results(det("Car", (300.0, 0.0, 400.0, 100.0), 0.9),
                    det("Pedestrian", (700.0, 0.0, 740.0, 100.0), 0.8))] * 3
    result = evaluate_arrays(frames, dets)
    for name in ("Car", "Pedestrian"):
        for difficulty in ("easy", "moderate", "hard"):
            c = cell(result, name, difficulty)
            assert (c.ap_r40, c.ap_r11) == (0.0, 0.0)
            assert not c.precision.any()
    assert cell(result, "Car").fp == 3


def test_ap_r11_and_ap_r40_come_from_the_same_41_vector():
    frames = [labels(gt("Car", BOX)), labels(gt("Car", BOX))]
    dets = [results(det("Car", (0.0, 0.0, 100.0, 90.0), 0.5), det("Car", IOU_08, 0.9)),
            results(det("Car", BOX, 0.4))]
    c = cell(evaluate_arrays(frames, dets), "Car")
    assert c.ap_r40 == pytest.approx(100 * c.precision[1:].sum() / 40)
    assert c.ap_r11 == pytest.approx(100 * c.precision[::4].sum() / 11)


def test_thresholds_keep_the_score_closer_to_each_recall_step():
    """n_gt = 80, 80 TPs: recall steps of 1/80 against targets k/40, so every other score."""
    scores = np.linspace(1.0, 0.2, 80)
    kept = score_thresholds(scores, 80)
    assert len(kept) == 41
    assert kept[0] == scores[0]
    assert kept[-1] == scores[-1]


def test_threshold_without_tp_or_fp_gives_nan_like_the_devkit():
    """0 / 0 is NaN in the C++; std::max_element keeps a leading NaN and skips later ones."""
    precision = interpolated_precision(np.array([0, 1, 0]), np.array([0, 1, 0]))
    assert math.isnan(precision[0])
    assert precision[1] == 0.5
    assert math.isnan(precision[2])
    assert not precision[3:].any()


def test_class_names_are_case_insensitive():
    frame = labels(gt("Car", BOX))
    dets = results(det("Car", BOX, 0.9))
    assert set(evaluate_arrays([frame], [dets], classes=["car"]).classes) == {"Car"}
    assert evaluate_arrays([frame], [dets], classes="car,Pedestrian").requested == (
        "Car", "Pedestrian")


def test_unknown_class_is_a_user_error():
    with pytest.raises(RoadsightError, match="Truck"):
        evaluate_arrays([labels()], [results()], classes=["Truck"])


def test_detections_without_scores_are_a_user_error():
    with pytest.raises(RoadsightError, match="score"):
        evaluate_arrays([labels(gt("Car", BOX))], [labels(gt("Car", BOX))])


def test_degenerate_threshold_gives_nan_ap_r11_as_the_devkit_prints():
    """Pass 1: the Van (first in file order) takes the 0.9 detection, the Car takes the 0.5
    one (TP score 0.5). Pass 2 at 0.5: the Van takes the 0.5 detection (higher IoU), the Car
    gets nothing, the 0.9 detection lies in a DontCare box: 0 TP, 0 FP, precision 0/0 = NaN.
    AP|R40 skips position 0 (0), AP|R11 includes it (NaN); JSON writes null."""
    frame = labels(gt("Van", BOX), gt("Car", (10.0, 0.0, 110.0, 100.0)),
                   gt("DontCare", IOU_08))
    dets = results(det("Car", IOU_08, 0.9), det("Car", (5.0, 0.0, 105.0, 100.0), 0.5))
    result = evaluate_arrays([frame], [dets])
    c = cell(result, "Car")
    assert math.isnan(c.precision[0])
    assert c.ap_r40 == 0.0
    assert math.isnan(c.ap_r11)
    assert result.to_json_dict()["classes"]["Car"]["moderate"]["ap_r11"] is None
