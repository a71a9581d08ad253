"""Loss terms (eq. 3.2–3.6 + background) and the final selection of boxes."""

from __future__ import annotations

import math

import pytest
import torch
from torchvision.models.detection._utils import BoxCoder

from roadsight.detect.loss import DetectionLoss
from roadsight.detect.matcher import IGNORED, NEGATIVE
from roadsight.detect.postprocess import Postprocess, class_scores

CODER = BoxCoder(weights=(1.0, 1.0, 1.0, 1.0))
A = 40  # anchors


def setup(n_classes: int = 2):
    anchors = torch.stack([torch.tensor([i * 10.0, 0.0, i * 10.0 + 20.0, 20.0]) for i in range(A)])
    target = {"boxes": anchors[[3]] + torch.tensor([1.0, 1.0, 2.0, 2.0]),
              "labels": torch.tensor([2])}
    matches = torch.full((1, A), NEGATIVE)
    matches[0, 3] = 0
    deltas = CODER.encode_single(target["boxes"].expand(A, 4), anchors)[None]  # exact boxes
    logits = torch.zeros(1, A, 1 + n_classes)
    return anchors, target, matches, deltas, logits


def test_exact_boxes_give_zero_box_loss_and_wrong_ones_do_not() -> None:
    anchors, target, matches, deltas, logits = setup()
    loss = DetectionLoss()(deltas, logits, anchors, matches, [target], CODER)
    assert loss["loss_box"].item() == pytest.approx(0.0, abs=1e-6)
    worse = DetectionLoss()(deltas + 0.5, logits, anchors, matches, [target], CODER)
    assert worse["loss_box"] > 0.1


def test_iou_term_is_zero_on_exact_boxes_grows_with_the_error_and_enters_the_total() -> None:
    anchors, target, matches, deltas, logits = setup()
    loss = DetectionLoss(iou_weight=2.0)
    assert "loss_iou" not in DetectionLoss()(deltas, logits, anchors, matches, [target], CODER)
    exact = loss(deltas, logits, anchors, matches, [target], CODER)
    assert exact["loss_iou"].item() == pytest.approx(0.0, abs=1e-6)
    shifted = deltas.clone().requires_grad_(True)
    off = loss(shifted + torch.tensor([0.5, 0.0, 0.0, 0.0]), logits, anchors, matches,
               [target], CODER)
    further = loss(deltas + torch.tensor([1.0, 0.0, 0.0, 0.0]), logits, anchors, matches,
                   [target], CODER)
    assert 0 < off["loss_iou"] < further["loss_iou"]
    without = DetectionLoss()(shifted + torch.tensor([0.5, 0.0, 0.0, 0.0]), logits, anchors,
                              matches, [target], CODER)
    torch.testing.assert_close(off["loss"], without["loss"] + off["loss_iou"])
    off["loss_iou"].backward()
    assert shifted.grad[0, 3, 0] > 0 and shifted.grad[0, :3].abs().sum() == 0  # the positive only


def test_hard_negative_mining_keeps_three_negatives_per_positive() -> None:
    anchors, target, matches, deltas, logits = setup()
    loss = DetectionLoss(negatives_per_positive=3, min_negatives=0)(
        deltas, logits, anchors, matches, [target], CODER)
    # Uniform logits over 3 columns: every term is log(3); 1 positive, 3 mined negatives.
    assert loss["loss_cls"].item() == pytest.approx(math.log(3))
    assert loss["loss_bg"].item() == pytest.approx(3 * math.log(3))
    assert loss["loss"].item() == pytest.approx(4 * math.log(3), rel=1e-5)


def test_hardest_negatives_are_the_ones_mined() -> None:
    anchors, target, matches, deltas, logits = setup()
    logits[0, 10, 1] = 5.0  # one confident false positive
    loss = DetectionLoss(negatives_per_positive=1, min_negatives=0)(
        deltas, logits, anchors, matches, [target], CODER)
    expected = -torch.log_softmax(torch.tensor([0.0, 5.0, 0.0]), 0)[0]
    assert loss["loss_bg"].item() == pytest.approx(expected.item(), rel=1e-5)


def test_class_weights_scale_the_positive_terms_of_their_class_only() -> None:
    anchors, target, matches, deltas, logits = setup()  # one positive, of class 2
    plain = DetectionLoss(min_negatives=0)(deltas + 0.5, logits, anchors, matches, [target],
                                           CODER)
    weighted = DetectionLoss(min_negatives=0, class_weights=[1.0, 3.0])(
        deltas + 0.5, logits, anchors, matches, [target], CODER)
    other = DetectionLoss(min_negatives=0, class_weights=[3.0, 1.0])(
        deltas + 0.5, logits, anchors, matches, [target], CODER)
    assert weighted["loss_cls"].item() == pytest.approx(3 * plain["loss_cls"].item())
    assert weighted["loss_box"].item() == pytest.approx(3 * plain["loss_box"].item())
    assert weighted["loss_bg"].item() == pytest.approx(plain["loss_bg"].item())
    assert other["loss_cls"].item() == pytest.approx(plain["loss_cls"].item())


def test_ignored_anchors_contribute_nothing() -> None:
    anchors, target, matches, deltas, logits = setup()
    logits[0, 20:, 1] = 9.0
    matches[0, 20:] = IGNORED
    loss = DetectionLoss(negatives_per_positive=3, min_negatives=0)(
        deltas, logits, anchors, matches, [target], CODER)
    assert loss["loss_bg"].item() == pytest.approx(3 * math.log(3))


def test_squeezedet_background_logs_objectness_terms() -> None:
    anchors, target, matches, deltas, logits = setup()
    logits[..., 0] = -20.0  # objectness ~0 everywhere
    loss = DetectionLoss(background="squeezedet")(deltas, logits, anchors, matches, [target], CODER)
    assert set(loss) == {"loss", "loss_cls", "loss_obj", "loss_bg", "loss_box"}
    # The positive's box is exact, so its objectness target is IoU 1: error ~1, weight 75.
    assert loss["loss_obj"].item() == pytest.approx(75.0, rel=1e-3)
    assert loss["loss_bg"].item() == pytest.approx(0.0, abs=1e-6)


def test_focal_background_sums_every_non_ignored_anchor_scaled_by_its_error() -> None:
    anchors, target, matches, deltas, logits = setup()  # 1 positive, 39 negatives
    matches[0, 30:] = IGNORED  # 10 of the negatives drop out
    logits[0, 5, 0] = 8.0  # one easy negative: confidently background
    loss = DetectionLoss(background="focal", focal_gamma=2.0)(
        deltas, logits, anchors, matches, [target], CODER)
    uniform = (1 - 1 / 3) ** 2 * math.log(3)  # p_true = 1/3 under uniform logits
    easy_p = math.exp(8.0) / (math.exp(8.0) + 2)
    easy = (1 - easy_p) ** 2 * -math.log(easy_p)
    assert loss["loss_cls"].item() == pytest.approx(uniform, rel=1e-5)
    assert loss["loss_bg"].item() == pytest.approx(28 * uniform + easy, rel=1e-5)
    # gamma 0 is plain cross-entropy over every non-ignored anchor.
    plain = DetectionLoss(background="focal", focal_gamma=0.0)(
        deltas, torch.zeros_like(logits), anchors, matches, [target], CODER)
    assert plain["loss_bg"].item() == pytest.approx(29 * math.log(3), rel=1e-5)


def test_class_scores_ssd_and_squeezedet() -> None:
    logits = torch.tensor([[[0.0, 0.0, 0.0]]])
    torch.testing.assert_close(class_scores(logits, "ssd"), torch.full((1, 1, 2), 1 / 3))
    torch.testing.assert_close(class_scores(logits, "focal"), class_scores(logits, "ssd"))
    torch.testing.assert_close(class_scores(logits, "squeezedet"), torch.full((1, 1, 2), 0.25))


def test_nms_is_per_class_and_boxes_are_clipped() -> None:
    boxes = torch.tensor([[[10.0, 10.0, 50.0, 50.0], [12.0, 12.0, 52.0, 52.0],
                           [80.0, -5.0, 120.0, 30.0]]])
    scores = torch.tensor([[[0.9, 0.0], [0.8, 0.7], [0.0, 0.6]]])
    out = Postprocess(score_threshold=0.05, nms_iou=0.4)(boxes, scores, (100, 100))[0]
    # box 1 as class 1 is suppressed by box 0; as class 2 it survives (other class).
    assert out["labels"].tolist() == [1, 2, 2]
    torch.testing.assert_close(out["scores"], torch.tensor([0.9, 0.7, 0.6]))
    torch.testing.assert_close(out["boxes"][2], torch.tensor([80.0, 0.0, 100.0, 30.0]))


def test_top_k_and_max_detections_bound_the_output() -> None:
    boxes = torch.stack([torch.tensor([i * 30.0, 0.0, i * 30.0 + 20, 20]) for i in range(10)])[None]
    scores = torch.linspace(0.1, 1.0, 10).view(1, 10, 1)
    out = Postprocess(pre_nms_top_k=5, max_detections=3)(boxes, scores, (1000, 1000))[0]
    torch.testing.assert_close(out["scores"], torch.tensor([1.0, 0.9, 0.8]))


def test_top_k_per_class_keeps_a_weak_class_that_a_shared_top_k_drops() -> None:
    # Ten well-separated boxes: cars score 0.5-0.95 everywhere, a pedestrian 0.2 on box 9.
    boxes = torch.stack([torch.tensor([i * 30.0, 0.0, i * 30.0 + 20, 20]) for i in range(10)])[None]
    scores = torch.zeros(1, 10, 2)
    scores[0, :, 0] = torch.linspace(0.5, 0.95, 10)
    scores[0, 9, 1] = 0.2
    shared = Postprocess(pre_nms_top_k=4)(boxes, scores, (1000, 1000))[0]
    assert shared["labels"].tolist() == [1, 1, 1, 1]
    per_class = Postprocess(pre_nms_top_k=4, top_k_per_class=True)(boxes, scores, (1000, 1000))[0]
    assert per_class["labels"].tolist() == [1, 1, 1, 1, 2]
    torch.testing.assert_close(per_class["scores"][-1], torch.tensor(0.2))


def test_bfloat16_head_outputs_give_the_float32_loss() -> None:
    # Under CPU autocast the head's outputs are bfloat16. A thin box far from the origin
    # (x 1000.5 -> 1001.9) rounds to zero width in bfloat16, so targets built in the outputs'
    # dtype give log(0) = inf; the loss must build them (and compute) in float32.
    anchors = torch.tensor([[995.0, 0.0, 1005.0, 40.0]] * 4)
    target = {"boxes": torch.tensor([[1000.5, 10.0, 1001.9, 40.0]]), "labels": torch.tensor([1])}
    matches = torch.tensor([[0, NEGATIVE, NEGATIVE, NEGATIVE]])
    deltas = torch.full((1, 4, 4), 0.125)  # exact in bfloat16
    logits = torch.zeros(1, 4, 3)
    exact = DetectionLoss()(deltas, logits, anchors, matches, [target], CODER)
    half = DetectionLoss()(deltas.bfloat16(), logits.bfloat16(), anchors, matches, [target],
                           CODER)
    assert torch.isfinite(half["loss"])
    assert half["loss_box"].item() == pytest.approx(exact["loss_box"].item(), rel=1e-6)


def test_box_voting_averages_the_overlapping_boxes_of_the_kept_ones_class_by_score() -> None:
    # Box 0 (0.9) suppresses box 1 (0.6, IoU 0.68) in NMS; voting pulls box 0 toward it.
    # Box 2 is the same class but overlaps box 0 by IoU < 0.5: not a voter. Box 3 overlaps
    # box 0 exactly but is another class: not a voter either (and kept in its own class).
    boxes = torch.tensor([[[10.0, 10.0, 50.0, 50.0], [14.0, 14.0, 54.0, 54.0],
                           [30.0, 30.0, 70.0, 70.0], [10.0, 10.0, 50.0, 50.0]]])
    scores = torch.tensor([[[0.9, 0.0], [0.6, 0.0], [0.3, 0.0], [0.0, 0.8]]])
    plain = Postprocess(score_threshold=0.05, nms_iou=0.4)(boxes, scores, (100, 100))[0]
    voted = Postprocess(score_threshold=0.05, nms_iou=0.4, box_voting=0.5)(
        boxes, scores, (100, 100))[0]
    assert voted["labels"].tolist() == plain["labels"].tolist() == [1, 2, 1]
    torch.testing.assert_close(voted["scores"], plain["scores"])
    expected = (0.9 * boxes[0, 0] + 0.6 * boxes[0, 1]) / 1.5  # 11.6, 11.6, 51.6, 51.6
    torch.testing.assert_close(voted["boxes"][0], expected)
    torch.testing.assert_close(voted["boxes"][1], boxes[0, 3])  # alone in its class
    torch.testing.assert_close(voted["boxes"][2], boxes[0, 2])  # box 0 is no voter of it
    torch.testing.assert_close(plain["boxes"][0], boxes[0, 0])


def test_merged_outputs_take_each_models_top_k_then_one_nms_and_vote() -> None:
    # Model a and model b each see the same car a little differently (IoU 0.68), and b alone
    # finds a second car. With pre_nms_top_k 2 per model, a shared top-k over both models'
    # four candidates would keep a's two boxes of the first car and drop b's second car.
    a_boxes = torch.tensor([[[10.0, 10.0, 50.0, 50.0], [11.0, 11.0, 51.0, 51.0],
                             [60.0, 60.0, 90.0, 90.0]]])
    a_scores = torch.tensor([[[0.9], [0.85], [0.0]]])
    b_boxes = torch.tensor([[[14.0, 14.0, 54.0, 54.0], [60.0, 60.0, 90.0, 90.0],
                             [0.0, 0.0, 5.0, 5.0]]])
    b_scores = torch.tensor([[[0.6], [0.5], [0.0]]])
    post = Postprocess(score_threshold=0.05, pre_nms_top_k=2, box_voting=0.5)
    merged = post.merged([(a_boxes, a_scores), (b_boxes, b_scores)], (100, 100))[0]
    assert merged["scores"].tolist() == pytest.approx([0.9, 0.5])
    voters = torch.cat([a_boxes[0, :2], b_boxes[0, :1]])
    expected = (torch.tensor([0.9, 0.85, 0.6])[:, None] * voters).sum(0) / 2.35
    torch.testing.assert_close(merged["boxes"][0], expected)  # both models' boxes averaged
    torch.testing.assert_close(merged["boxes"][1], b_boxes[0, 1])
    # One model's outputs merged are exactly the plain call.
    alone = post.merged([(a_boxes, a_scores)], (100, 100))[0]
    plain = post(a_boxes, a_scores, (100, 100))[0]
    for key in ("boxes", "scores", "labels"):
        torch.testing.assert_close(alone[key], plain[key])
