"""ONNX export: same raw head outputs (1e-4) and identical detections on ONNX Runtime."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from roadsight.core.config import config_to_dict
from roadsight.detect.model import build_detector
from roadsight.detect.predictor import OnnxPredictor, TorchPredictor, to_input


@pytest.mark.parametrize("test_time", ["plain", "flip-and-voting", "scales-flip-and-voting"])
def test_onnx_export_matches_pytorch(tmp_path, tiny_config, test_time) -> None:
    from roadsight.detect.export import export_onnx

    torch.manual_seed(0)
    config = tiny_config(**{"postprocess.score_threshold": 0.0,
                            "postprocess.test_time_flip": test_time != "plain",
                            "postprocess.box_voting": 0.0 if test_time == "plain" else 0.5,
                            "postprocess.test_time_scales":
                                "[1.0,0.75,1.25]" if test_time.startswith("scales") else "[1.0]"})
    model = build_detector(config).eval()
    for module in model.modules():  # non-trivial BatchNorm statistics, as after training
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.5, 0.5)
            module.running_var.uniform_(0.5, 2.0)
    # Well-separated scores, as a trained head gives (an untrained one ties everywhere).
    torch.nn.init.normal_(model.head.convs[0].weight, std=0.3)
    with torch.no_grad():  # but modest box offsets, so the top boxes land inside the image
        conv = model.head.convs[0]
        conv.weight.view(-1, model.head.num_outputs, *conv.weight.shape[1:])[:, :4] *= 0.1
    path = export_onnx(model, config_to_dict(config), tmp_path / "m.onnx")
    onnx_predictor = OnnxPredictor(path)
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, size=(60, 130, 3), dtype=np.uint8) for _ in range(3)]
    x = to_input(images, model.input_size)
    raw = onnx_predictor.raw(x)  # batch of 3 through a graph exported with batch 1
    with torch.no_grad():
        deltas, logits, _ = model.predict_raw(x)
    np.testing.assert_allclose(raw["deltas"], deltas.numpy(), atol=1e-4)
    np.testing.assert_allclose(raw["logits"], logits.numpy(), atol=1e-4)
    ours, theirs = TorchPredictor(model)(images), onnx_predictor(images)
    for a, b in zip(ours, theirs, strict=True):
        assert a["labels"].tolist() == b["labels"].tolist()
        np.testing.assert_allclose(a["boxes"], b["boxes"], atol=1e-3)
        np.testing.assert_allclose(a["scores"], b["scores"], atol=1e-5)
        assert a["boxes"][:, 2].max() <= 130  # in the original image's pixels


def test_export_leaves_the_model_unchanged(tmp_path, tiny_config) -> None:
    from roadsight.detect.export import export_onnx

    config = tiny_config()
    model = build_detector(config).eval()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    export_onnx(model, config_to_dict(config), tmp_path / "m.onnx")
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())
