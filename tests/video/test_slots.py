"""Slot LSTM against a fake detector output: starts as Base, state follows objects, learns."""

from __future__ import annotations

import pytest
import torch

from roadsight.video.candidates import FrameCandidates, top_k_candidates
from roadsight.video.convlstm import BottleneckConvLSTM
from roadsight.video.loss import SlotLoss
from roadsight.video.slots import (
    SlotLSTM,
    SlotState,
    carry_state,
    decode_deltas,
    encode_boxes,
)

C, CF = 2, 8


def _frame(boxes: torch.Tensor, scores: torch.Tensor | None = None, seed: int = 0,
           ) -> FrameCandidates:
    generator = torch.Generator().manual_seed(seed)
    b, k = boxes.shape[:2]
    if scores is None:
        scores = torch.rand(b, k, C, generator=generator) * 0.5
    features = torch.rand(b, CF, 8, 16, generator=generator)
    return FrameCandidates(boxes=boxes, scores=scores, features=features, stride=8,
                           image_size=(64, 128))


def _boxes(*xs: float) -> torch.Tensor:
    return torch.tensor([[[x, 10.0, x + 30.0, 40.0] for x in xs]])


@pytest.mark.parametrize("variant", ["D", "F", "FD"])
def test_untrained_refiner_returns_the_detector_candidates(variant: str) -> None:
    torch.manual_seed(0)
    refiner = SlotLSTM(variant, C, CF, hidden=16, feature_dim=8)
    frame = _frame(_boxes(5, 40, 80))
    output, state = refiner(frame, None)
    torch.testing.assert_close(output.boxes, frame.boxes)
    torch.testing.assert_close(output.scores, frame.scores, atol=1e-6, rtol=1e-5)
    assert state.hidden.shape == (1, 3, 16)
    # and it still is after a frame of history: the heads start at zero
    output, _ = refiner(_frame(_boxes(7, 42, 82), seed=1), state)
    torch.testing.assert_close(output.boxes, _boxes(7, 42, 82))


def test_variants_read_what_their_name_says() -> None:
    d, f = SlotLSTM("D", C, CF, 16, 8), SlotLSTM("F", C, CF, 16, 8)
    fd = SlotLSTM("FD", C, CF, 16, 8)
    assert d.cell.input_size == 4 + C
    assert f.cell.input_size == 2 * 8
    assert fd.cell.input_size == 4 + C + 2 * 8
    frame = _frame(_boxes(5, 40))
    changed = _frame(_boxes(5, 40), seed=1)  # same boxes, other scores and features
    changed = FrameCandidates(boxes=frame.boxes, scores=frame.scores,
                              features=changed.features, stride=8, image_size=(64, 128))
    # D ignores the image; F sees it
    torch.testing.assert_close(d(frame, None)[1].hidden, d(changed, None)[1].hidden)
    assert not torch.allclose(f(frame, None)[1].hidden, f(changed, None)[1].hidden)
    with pytest.raises(ValueError, match="variant"):
        SlotLSTM("X", C, CF)


def test_state_follows_the_object_not_the_slot_index() -> None:
    hidden = torch.tensor([[[1.0], [2.0]]])
    previous = SlotState(boxes=_boxes(0, 100), hidden=hidden, cell=hidden * 10)
    # next frame: slot order swapped, objects moved a little, plus a newcomer far away
    h, c = carry_state(previous, _boxes(102, 3, 50), min_iou=0.3)
    assert h[0, :, 0].tolist() == [2.0, 1.0, 0.0]
    assert c[0, :, 0].tolist() == [20.0, 10.0, 0.0]


def test_streaming_outputs_do_not_depend_on_slot_order() -> None:
    torch.manual_seed(0)
    refiner = SlotLSTM("D", C, CF, hidden=16, feature_dim=8)
    for p in (refiner.score_head.weight, refiner.box_head.weight):
        torch.nn.init.normal_(p, std=0.5)
    scores = torch.rand(1, 3, C)
    first = _frame(_boxes(0, 40, 90), scores)
    second = _frame(_boxes(4, 44, 94), scores)
    _, state = refiner(first, None)
    out, _ = refiner(second, state)
    order = torch.tensor([2, 0, 1])
    permuted = _frame(second.boxes[:, order], scores[:, order])
    _, state_p = refiner(_frame(first.boxes[:, order], scores[:, order]), None)
    out_p, _ = refiner(permuted, state_p)
    torch.testing.assert_close(out_p.scores, out.scores[:, order])


def test_box_coding_round_trips() -> None:
    boxes = torch.tensor([[10.0, 20.0, 50.0, 60.0], [0.0, 0.0, 5.0, 8.0]])
    goal = torch.tensor([[12.0, 18.0, 55.0, 66.0], [1.0, 1.0, 4.0, 9.0]])
    torch.testing.assert_close(decode_deltas(encode_boxes(goal, boxes), boxes), goal)


def test_slot_targets_positive_background_and_ignored() -> None:
    loss = SlotLoss()
    candidates = torch.tensor([[0.0, 0.0, 40.0, 40.0],     # on the car: positive
                               [20.0, 0.0, 60.0, 40.0],    # IoU 1/3 -> background
                               [8.0, 0.0, 48.0, 40.0],     # IoU ~0.67 -> positive
                               [14.0, 0.0, 54.0, 40.0],    # IoU 0.48 -> ignored
                               [100.0, 0.0, 120.0, 20.0]])  # inside DontCare -> ignored
    target = {"boxes": torch.tensor([[0.0, 0.0, 40.0, 40.0]]), "labels": torch.tensor([2]),
              "ignore": torch.tensor([[95.0, 0.0, 125.0, 25.0]])}
    classes, weight, positive, _ = loss.targets(candidates, target, num_classes=2)
    assert positive.tolist() == [True, False, True, False, False]
    assert weight.tolist() == [1.0, 1.0, 1.0, 0.0, 0.0]
    assert classes[:, 1].tolist() == [1.0, 0.0, 1.0, 0.0, 0.0]
    assert classes[:, 0].sum() == 0


def test_refiner_learns_to_fix_a_detector_that_misses_when_occluded() -> None:
    """D: the detector's score of the one object flickers; history tells it is still there."""
    torch.manual_seed(0)
    refiner = SlotLSTM("D", C, CF, hidden=16, feature_dim=8)
    optimizer = torch.optim.Adam(refiner.parameters(), lr=0.02)
    loss_fn = SlotLoss()
    target = [{"boxes": torch.tensor([[5.0, 10.0, 35.0, 40.0]]), "labels": torch.tensor([1])}]

    def clip_loss() -> torch.Tensor:
        state, total = None, 0.0
        for t in range(4):
            score = 0.9 if t % 2 == 0 else 0.05   # every other frame the detector misses it
            scores = torch.tensor([[[score, 0.0], [0.3, 0.0]]])
            frame = _frame(_boxes(5, 90), scores, seed=t)
            out, state = refiner(frame, state)
            total = total + loss_fn(frame.boxes, out, target)["loss"]
        return total / 4

    start = clip_loss().item()
    for _ in range(30):
        optimizer.zero_grad()
        value = clip_loss()
        value.backward()
        optimizer.step()
    assert value.item() < 0.5 * start


def test_top_k_keeps_the_best_anchors_with_their_boxes() -> None:
    boxes = torch.arange(5 * 4, dtype=torch.float32).view(1, 5, 4)
    scores = torch.tensor([[[0.1, 0.0], [0.0, 0.9], [0.5, 0.0], [0.0, 0.0], [0.2, 0.3]]])
    top_boxes, top_scores = top_k_candidates(boxes, scores, 2)
    torch.testing.assert_close(top_boxes[0], boxes[0, [1, 2]])
    torch.testing.assert_close(top_scores[0], scores[0, [1, 2]])


def test_convlstm_starts_as_identity_and_carries_state() -> None:
    torch.manual_seed(0)
    cell = BottleneckConvLSTM(CF, hidden=4, bottleneck=4)
    x = torch.rand(2, CF, 6, 10)
    y, state = cell(x, None)
    torch.testing.assert_close(y, x)
    torch.nn.init.normal_(cell.project.weight, std=0.5)
    y1, state = cell(x, state)
    y2, _ = cell(x, state)
    assert not torch.allclose(y1, y2)   # same input, different history -> different output
