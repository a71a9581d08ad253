"""Box coding (eq. 3.1 / 3.5) and anchor matching rules."""

from __future__ import annotations

import torch
from torchvision.models.detection._utils import BoxCoder

from roadsight.detect.matcher import IGNORED, NEGATIVE, Matcher


def test_coder_round_trip_and_eq_3_1_parametrisation() -> None:
    coder = BoxCoder(weights=(1.0, 1.0, 1.0, 1.0))
    anchors = torch.tensor([[0.0, 0.0, 10.0, 20.0], [50.0, 50.0, 90.0, 70.0]])
    boxes = torch.tensor([[2.0, 3.0, 14.0, 21.0], [40.0, 52.0, 100.0, 80.0]])
    deltas = coder.encode_single(boxes, anchors)
    torch.testing.assert_close(coder.decode_single(deltas, anchors), boxes)
    # eq. 3.1: x = x̂ + ŵ·δx, w = ŵ·exp(δw) -> δx = (8 - 5) / 10, δw = log(12 / 10)
    torch.testing.assert_close(deltas[0, [0, 2]], torch.tensor([0.3, torch.log(torch.tensor(1.2))]))


ANCHORS = torch.tensor([
    [0.0, 0.0, 10.0, 10.0],     # 0: far from the ground truth
    [100.0, 100.0, 140.0, 140.0],  # 1: IoU 0.39 with the GT: its best anchor
    [200.0, 0.0, 240.0, 40.0],  # 2: inside the DontCare region
    [300.0, 300.0, 340.0, 340.0],  # 3: background
])


def test_every_ground_truth_gets_its_best_anchor_even_below_threshold() -> None:
    gt = torch.tensor([[110.0, 110.0, 150.0, 150.0]])
    matches = Matcher(positive_iou=0.7)(ANCHORS, gt)
    assert matches[1] == 0
    assert matches[0] == NEGATIVE and matches[3] == NEGATIVE


def test_anchors_above_positive_iou_are_matched_too() -> None:
    anchors = torch.tensor([[0.0, 0.0, 40.0, 40.0], [1.0, 1.0, 41.0, 41.0], [2, 2, 42, 42]])
    matches = Matcher(positive_iou=0.7)(anchors, torch.tensor([[0.0, 0.0, 40.0, 40.0]]))
    assert matches.tolist() == [0, 0, 0]


def test_near_misses_between_thresholds_are_left_out() -> None:
    anchors = torch.tensor([[0.0, 0.0, 40.0, 40.0], [0.0, 0.0, 40.0, 60.0]])
    matches = Matcher(positive_iou=0.7, negative_iou=0.4)(anchors,
                                                            torch.tensor([[0.0, 0.0, 40.0, 40.0]]))
    assert matches.tolist() == [0, IGNORED]  # IoU 0.67: neither matched nor background


def test_dontcare_regions_produce_no_negatives() -> None:
    dontcare = torch.tensor([[190.0, -10.0, 260.0, 60.0]])
    matches = Matcher()(ANCHORS, torch.zeros(0, 4), dontcare)
    assert matches[2] == IGNORED
    assert matches[0] == NEGATIVE and matches[3] == NEGATIVE


def test_a_frame_without_objects_is_all_background() -> None:
    assert (Matcher()(ANCHORS, torch.zeros(0, 4)) == NEGATIVE).all()


def test_best_k_gives_a_thin_box_its_k_best_anchors_above_the_floor() -> None:
    # Four anchors sliding off a 10x30 box: IoU 1, 0.6, 0.33, 0.05.
    gt = torch.tensor([[0.0, 0.0, 10.0, 30.0]])
    anchors = torch.tensor([[0.0, 0.0, 10.0, 30.0], [2.5, 0.0, 12.5, 30.0],
                            [5.0, 0.0, 15.0, 30.0], [9.0, 0.0, 19.0, 30.0]])
    assert Matcher(positive_iou=0.7)(anchors, gt).tolist() == [0, IGNORED, NEGATIVE, NEGATIVE]
    three = Matcher(positive_iou=0.7, best_k=3, best_k_iou=0.3)(anchors, gt)
    assert three.tolist() == [0, 0, 0, NEGATIVE]
    # The floor keeps a far anchor out however large k is.
    assert Matcher(positive_iou=0.7, best_k=4, best_k_iou=0.3)(anchors, gt)[3] == NEGATIVE
