"""Detector assembly: tap fusion, output contract, boxes in original pixels, reloading."""

from __future__ import annotations

import pytest
import torch

import roadsight
from roadsight.core.checkpoint import save_checkpoint
from roadsight.core.config import apply_overrides, config_to_dict
from roadsight.detect.config import load_detect_config
from roadsight.detect.model import build_detector


def test_three_tap_preset_concatenates_same_stride_and_splits_anchors_by_scale() -> None:
    config = load_detect_config("squeezenet-v2-3tap").model
    config = apply_overrides(config, ["backbone.weights=null", "input_size=[256,128]"])
    model = build_detector(config)
    assert model.head.groups == [["fire11", "fire9"], ["fire6"]]
    assert model.head.convs[0].in_channels == 512 + 512
    fine = model.anchors.shapes1  # stride 8 takes the smallest anchors
    coarse = model.anchors.shapes0
    assert fine.prod(1).max() <= coarse.prod(1).min()
    model.eval()
    with torch.no_grad():
        deltas, logits, anchors = model.raw(torch.rand(1, 3, 128, 256))
    expected = 8 * 16 * 4 + 16 * 32 * 5  # cells × anchors of the s16 and s8 maps
    assert deltas.shape == (1, expected, 4) and logits.shape == (1, expected, 1 + 3)
    assert anchors.shape == (expected, 4)


def test_training_returns_named_losses_and_eval_returns_detections(tiny_config) -> None:
    model = build_detector(tiny_config())
    images = torch.rand(2, 3, 48, 96)
    targets = [{"boxes": torch.tensor([[10.0, 10.0, 40.0, 30.0]]), "labels": torch.tensor([1]),
                "ignore": torch.zeros(0, 4)},
               {"boxes": torch.zeros(0, 4), "labels": torch.zeros(0, dtype=torch.int64)}]
    losses = model.train()(images, targets)
    assert {"loss", "loss_cls", "loss_bg", "loss_box"} <= set(losses)
    losses["loss"].backward()
    out = model.eval()(images)
    assert len(out) == 2 and set(out[0]) == {"boxes", "scores", "labels"}


def test_boxes_come_back_in_the_pixels_of_the_image_passed_in(tiny_config) -> None:
    torch.manual_seed(0)
    model = build_detector(tiny_config(**{"postprocess.score_threshold": 0.0})).eval()
    small = torch.rand(1, 3, 48, 96)
    big = torch.nn.functional.interpolate(small, size=(96, 192), mode="bilinear")
    with torch.no_grad():
        at_input = model(small)[0]
        at_double = model(big)[0]
        at_named = model(small, original_sizes=[(480, 960)])[0]
    assert at_input["boxes"][:, 2].max() <= 96 and at_input["boxes"][:, 3].max() <= 48
    torch.testing.assert_close(at_named["boxes"], at_input["boxes"] * 10)
    assert at_double["boxes"][:, 2].max() > 96  # mapped to 192-pixel-wide frame


def test_roadsight_load_rebuilds_the_model_from_a_checkpoint(tmp_path, tiny_config) -> None:
    config = tiny_config()
    model = build_detector(config)
    save_checkpoint(tmp_path / "m.pt", task="detect", config={"model": config_to_dict(config)},
                    model=model)
    again = roadsight.load(tmp_path / "m.pt")
    x = torch.rand(1, 3, 48, 96)
    with torch.no_grad():
        torch.testing.assert_close(again.raw(x)[1], model.eval().raw(x)[1])


def test_densified_thin_anchors_widen_the_head_and_keep_the_output_contract(tiny_config) -> None:
    # Stride 8: the 15- and 25-px anchors are wider than a cell, the 6-px one is not.
    plain = build_detector(tiny_config(anchors="[[6,12],[15,12],[25,18]]"))
    dense = build_detector(tiny_config(anchors="[[6,12],[15,12],[25,18]]", anchor_densify=2))
    assert plain.anchors.anchors_per_cell() == [3] and dense.anchors.anchors_per_cell() == [4]
    assert dense.head.convs[0].out_channels == 4 * (4 + 1 + 1)
    with torch.no_grad():
        deltas, _, anchors = dense.eval().raw(torch.rand(1, 3, 48, 96))
    cells = 6 * 12
    assert deltas.shape == (1, cells * 4, 4) and anchors.shape == (cells * 4, 4)
    # Cell 0's two 6-px copies sit 4 px apart, at the cell centre -/+ 2 px.
    centres = (anchors[:2, 0] + anchors[:2, 2]) / 2
    assert (centres[1] - centres[0]).item() == 4.0


def test_fpn_neck_feeds_the_deep_tap_into_the_fine_map_and_round_trips(tmp_path) -> None:
    base = apply_overrides(load_detect_config("synth-cpu-10m").model,
                           ["backbone.taps=[fire11,fire5]", "input_size=[128,64]",
                            "anchors=[[8,20],[14,30],[30,20],[60,40]]", "fpn_channels=0",
                            "anchor_densify=1"])
    fused = build_detector(apply_overrides(base, ["fpn_channels=32"])).eval()
    plain = build_detector(base).eval()
    assert [conv.in_channels for conv in fused.head.convs] == [32, 32]
    assert fused.tap_channels == {"fire11": 32, "fire5": 32}
    assert plain.tap_channels == {"fire11": 768, "fire5": 256}
    x = torch.rand(1, 3, 64, 128)

    def fine_map_gradient(model):
        """Gradient on fire10's weights of the stride-8 map's logits (cells past stride 16's)."""
        model.zero_grad()
        _, logits, _ = model.raw(x)
        logits[:, 4 * 8 * 2:].sum().backward()  # 4x8 stride-16 cells x 2 anchors come first
        return model.backbone.stages["fire10"][0].squeeze[0].weight.grad

    assert fine_map_gradient(fused).abs().sum() > 0  # the deep tap reaches the fine map
    grad = fine_map_gradient(plain)
    assert grad is None or grad.abs().sum() == 0  # without the neck it does not
    save_checkpoint(tmp_path / "m.pt", task="detect",
                    config={"model": config_to_dict(apply_overrides(base, ["fpn_channels=32"]))},
                    model=fused)
    again = roadsight.load(tmp_path / "m.pt")
    with torch.no_grad():
        torch.testing.assert_close(again.raw(x)[1], fused.raw(x)[1])


def test_test_time_flip_adds_the_mirrored_images_boxes_in_the_images_own_frame(tiny_config
                                                                              ) -> None:
    torch.manual_seed(0)
    model = build_detector(tiny_config()).eval()
    torch.nn.init.normal_(model.head.convs[0].weight, std=0.1)  # offsets that are not ~0
    image = torch.rand(1, 3, 48, 96)
    with torch.no_grad():
        deltas, logits, anchors = model.raw(image)
        m_deltas, m_logits, _ = model.raw(image.flip(-1))
        model.postprocess.test_time_flip = True
        both_deltas, both_logits, both_anchors = model.predict_raw(image)
    n = anchors.shape[0]
    assert both_deltas.shape == (1, 2 * n, 4) and both_anchors.shape == (2 * n, 4)
    torch.testing.assert_close(both_logits, torch.cat([logits, m_logits], dim=1))
    decoded = model.decode(both_deltas, both_anchors)[0]
    torch.testing.assert_close(decoded[:n], model.decode(deltas, anchors)[0])
    on_mirror = model.decode(m_deltas, anchors)[0]  # boxes in the mirrored image's pixels
    x1, y1, x2, y2 = on_mirror.unbind(1)
    torch.testing.assert_close(decoded[n:], torch.stack([96 - x2, y1, 96 - x1, y2], 1))


def test_test_time_scales_add_each_resized_views_boxes_mapped_back_to_the_input_frame(
        tiny_config) -> None:
    import torch.nn.functional as F

    torch.manual_seed(0)
    model = build_detector(tiny_config()).eval()
    torch.nn.init.normal_(model.head.convs[0].weight, std=0.1)  # offsets that are not ~0
    image = torch.rand(1, 3, 48, 96)
    small = F.interpolate(image, size=(36, 72), mode="bilinear", align_corners=False)
    with torch.no_grad():
        deltas, logits, anchors = model.raw(image)
        s_deltas, s_logits, s_anchors = model.raw(small, (36, 72))  # a view in its own pixels
        model.postprocess.test_time_scales = [1.0, 0.75]
        both_deltas, both_logits, both_anchors = model.predict_raw(image)
        model.postprocess.test_time_flip = True
        four = model.predict_raw(image)
    n, m = anchors.shape[0], s_anchors.shape[0]
    assert 0 < m < n and both_anchors.shape == (n + m, 4)
    torch.testing.assert_close(both_logits, torch.cat([logits, s_logits], dim=1))
    decoded = model.decode(both_deltas, both_anchors)[0]
    torch.testing.assert_close(decoded[:n], model.decode(deltas, anchors)[0])
    on_view = model.decode(s_deltas, s_anchors)[0]  # boxes in the 72x36 view's pixels
    torch.testing.assert_close(decoded[n:], on_view * torch.tensor([96 / 72, 48 / 36] * 2))
    # With the flip, every scale is seen plain then mirrored: 2n + 2m anchors, in that order.
    assert four[2].shape == (2 * n + 2 * m, 4)
    torch.testing.assert_close(four[2][2 * n:2 * n + m], both_anchors[n:])


def test_test_time_scales_are_checked_against_the_input_size(tiny_config) -> None:
    import dataclasses

    from roadsight.core.config import apply_overrides
    from roadsight.core.errors import ConfigError
    from roadsight.detect.config import DetectConfig, check_detect_config

    base = dataclasses.replace(DetectConfig(), model=tiny_config())  # 96x48
    check_detect_config(apply_overrides(base, ["model.postprocess.test_time_scales=[0.7,1.5]"]))
    for bad in ("[]", "[0.6]", "[1.0,-1.0]"):  # 0.6 x 48 px < 32 px
        with pytest.raises(ConfigError, match=r"model\.postprocess\.test_time_scales"):
            check_detect_config(apply_overrides(
                base, [f"model.postprocess.test_time_scales={bad}"]))
