"""Static INT8 export: trunk quantized, prediction convs and decode float, outputs near fp32."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
import torch

from roadsight.core.config import config_to_dict
from roadsight.core.errors import RoadsightError
from roadsight.detect.model import build_detector
from roadsight.detect.predictor import OnnxPredictor, to_input


@pytest.fixture
def exported(tmp_path, tiny_config):
    from roadsight.detect.export import export_onnx, quantize_int8

    torch.manual_seed(0)
    config = tiny_config()
    model = build_detector(config).eval()
    torch.nn.init.normal_(model.head.convs[0].weight, std=0.05)
    fp32 = export_onnx(model, config_to_dict(config), tmp_path / "m.onnx")
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, size=(48, 96, 3), dtype=np.uint8) for _ in range(4)]
    int8 = quantize_int8(fp32, tmp_path / "m.int8.onnx", frames, model.input_size)
    return fp32, int8, frames


def _producers(graph) -> dict[str, onnx.NodeProto]:
    return {out: node for node in graph.node for out in node.output}


def test_int8_quantizes_the_trunk_and_keeps_the_prediction_conv_and_decode_float(
        exported) -> None:
    _, int8, _ = exported
    graph = onnx.load(str(int8)).graph
    producers = _producers(graph)
    convs = [n for n in graph.node if n.op_type == "Conv"]
    head = [n for n in convs if n.input[1] == "detector.head.convs.0.weight"]
    assert len(head) == 1  # its weight is the float initializer itself, not a dequantized one
    trunk_weights = [producers.get(n.input[1]) for n in convs if n not in head]
    assert trunk_weights and all(w is not None and w.op_type == "DequantizeLinear"
                                 for w in trunk_weights)
    # Nothing after the prediction conv is quantized: the decode (Exp) reads float tensors.
    consumers: dict[str, list[onnx.NodeProto]] = {}
    for node in graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    stack, seen = list(head), set()
    while stack:
        node = stack.pop()
        if node.name in seen:
            continue
        seen.add(node.name)
        assert node.op_type not in ("QuantizeLinear", "DequantizeLinear"), node.name
        stack.extend(c for out in node.output for c in consumers.get(out, []))
    assert any(graph.node[i].op_type == "Exp" for i in range(len(graph.node))
               if graph.node[i].name in seen)


def test_int8_outputs_stay_close_to_fp32_and_keep_the_model_config(exported) -> None:
    fp32, int8, frames = exported
    ours, theirs = OnnxPredictor(fp32), OnnxPredictor(int8)
    assert theirs.classes == ours.classes and theirs.input_size == ours.input_size
    x = to_input(frames, ours.input_size)
    a, b = ours.raw(x), theirs.raw(x)
    spread = a["logits"].max() - a["logits"].min()
    assert np.abs(a["logits"] - b["logits"]).mean() < 0.01 * spread
    assert not np.array_equal(a["logits"], b["logits"])  # it did quantize


def test_int8_without_calibration_frames_is_refused(tmp_path, tiny_config) -> None:
    from roadsight.detect.export import export_onnx, quantize_int8

    config = tiny_config()
    fp32 = export_onnx(build_detector(config).eval(), config_to_dict(config), tmp_path / "m.onnx")
    with pytest.raises(RoadsightError, match="at least one frame"):
        quantize_int8(fp32, tmp_path / "q.onnx", [], (48, 96))
