"""Static INT8 export: normalisation folded into a float stem, INT8 trunk and prediction conv
(a range per output channel), float decode, byte-copy concats; outputs near fp32."""

from __future__ import annotations

import copy
import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from onnx import helper, numpy_helper

from roadsight.core.config import config_from_dict, config_to_dict
from roadsight.core.errors import RoadsightError
from roadsight.detect import int8_graph
from roadsight.detect.config import ModelConfig
from roadsight.detect.model import build_detector
from roadsight.detect.predictor import CONFIG_KEY, OnnxPredictor, to_input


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


def _consumers(graph) -> dict[str, list[onnx.NodeProto]]:
    found: dict[str, list[onnx.NodeProto]] = {}
    for node in graph.node:
        for name in node.input:
            found.setdefault(name, []).append(node)
    return found


def _run(proto: onnx.ModelProto, x: np.ndarray, outputs: list[str]) -> list[np.ndarray]:
    probe = copy.deepcopy(proto)
    del probe.graph.output[:]
    probe.graph.output.extend(helper.make_tensor_value_info(name, onnx.TensorProto.FLOAT, None)
                              for name in outputs)
    session = ort.InferenceSession(probe.SerializeToString(), providers=["CPUExecutionProvider"])
    return session.run(None, {"images": x})


def test_int8_quantizes_the_prediction_conv_and_keeps_the_decode_float(exported) -> None:
    _, int8, _ = exported
    graph = onnx.load(str(int8)).graph
    producers, consumers = _producers(graph), _consumers(graph)
    (head,) = [n for n in graph.node if n.op_type == "Conv"
               and n.input[1].startswith("detector.head.")]
    assert producers[head.input[1]].op_type == "DequantizeLinear"  # int8 weights
    (q,) = consumers[head.output[0]]
    assert q.op_type == "QuantizeLinear"  # int8 output: DQ -> Conv -> Q fuses to QLinearConv
    (dq,) = consumers[q.output[0]]
    (unscale,) = consumers[dq.output[0]]
    assert unscale.op_type == "Mul"  # the per-channel range restored in float
    # Nothing after it is quantized: the decode (Exp) reads float tensors.
    stack, seen = [unscale], set()
    while stack:
        node = stack.pop()
        if node.name in seen:
            continue
        seen.add(node.name)
        assert node.op_type not in ("QuantizeLinear", "DequantizeLinear"), node.name
        stack.extend(c for out in node.output for c in consumers.get(out, []))
    assert any(n.op_type == "Exp" for n in graph.node if n.name in seen)


def test_int8_keeps_the_stem_float_up_to_the_fire2_squeeze(exported) -> None:
    _, int8, _ = exported
    graph = onnx.load(str(int8)).graph
    producers = _producers(graph)
    convs = [n for n in graph.node if n.op_type == "Conv"]
    conv1, squeeze = convs[0], convs[1]
    assert "conv1" in conv1.name and "fire2" in squeeze.name and "squeeze" in squeeze.name
    initializers = {t.name for t in graph.initializer}
    # float weights, read straight from the initializers; conv1 reads the raw images
    assert conv1.input[1] in initializers and squeeze.input[1] in initializers
    assert conv1.input[0] == "images"
    assert not any(n.op_type in ("Sub", "Div") and "images" in n.input for n in graph.node)
    # the first quantized tensor is the squeeze's output, after its ReLU
    first_q = next(n for n in graph.node if n.op_type == "QuantizeLinear"
                   and n.input[0] not in initializers)
    relu = producers[first_q.input[0]]
    assert relu.op_type == "Relu" and producers[relu.input[0]] is squeeze
    # every later conv is int8
    assert all(producers[n.input[1]].op_type == "DequantizeLinear" for n in convs[2:])


def test_int8_concat_inputs_share_the_output_quantization(exported) -> None:
    _, int8, _ = exported
    graph = onnx.load(str(int8)).graph
    producers, consumers = _producers(graph), _consumers(graph)
    values = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    concats = [n for n in graph.node if n.op_type == "Concat"
               and consumers[n.output[0]][0].op_type == "QuantizeLinear"]
    assert len(concats) == 4  # fire2 .. fire5
    for concat in concats:
        out_q = consumers[concat.output[0]][0]
        for name in concat.input:
            dq = producers[name]
            assert dq.op_type == "DequantizeLinear"
            assert values[dq.input[1]] == values[out_q.input[1]]
            assert values[dq.input[2]] == values[out_q.input[2]]


def test_int8_outputs_stay_close_to_fp32_and_keep_the_model_config(exported) -> None:
    fp32, int8, frames = exported
    ours, theirs = OnnxPredictor(fp32), OnnxPredictor(int8)
    assert theirs.classes == ours.classes and theirs.input_size == ours.input_size
    x = to_input(frames, ours.input_size)
    a, b = ours.raw(x), theirs.raw(x)
    spread = a["logits"].max() - a["logits"].min()
    assert np.abs(a["logits"] - b["logits"]).mean() < 0.01 * spread
    assert not np.array_equal(a["logits"], b["logits"])  # it did quantize


def test_folded_normalisation_equals_the_original_away_from_the_padded_border(exported) -> None:
    fp32, _, frames = exported
    original = onnx.load(str(fp32))
    conv1 = next(n for n in original.graph.node if n.op_type == "Conv").output[0]
    folded = copy.deepcopy(original)
    assert int8_graph.fold_input_normalisation(folded)
    x = to_input(frames, (48, 96)).numpy()
    (a,), (b,) = _run(original, x, [conv1]), _run(folded, x, [conv1])
    # conv1 is 3x3, stride 2, padding 1 on an even input: only its top row and left column
    # read padding, where the fold sees black instead of the mean colour
    np.testing.assert_allclose(b[..., 1:, 1:], a[..., 1:, 1:], rtol=1e-5, atol=1e-4)
    assert np.abs(b[..., 0, :] - a[..., 0, :]).max() > 1e-2


def test_rescaled_prediction_convs_compute_the_same_outputs_in_float(exported) -> None:
    fp32, _, frames = exported
    original = onnx.load(str(fp32))
    meta = {e.key: e.value for e in original.metadata_props}
    config = config_from_dict(ModelConfig, json.loads(meta[CONFIG_KEY]))
    rescaled = copy.deepcopy(original)
    x = to_input(frames, (48, 96)).numpy()
    overrides = int8_graph.rescale_prediction_convs(rescaled, [x[:2], x[2:]], config)
    (name,) = overrides
    assert overrides[name][0]["rmin"] == -1 and overrides[name][0]["rmax"] == 1
    outputs = ["deltas", "logits", "boxes"]
    for a, b in zip(_run(original, x, outputs), _run(rescaled, x, outputs), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-4)
    (scaled,) = _run(rescaled, x, [name])
    assert np.abs(scaled).max() > 0.5  # the rescaled channels use the [-1, 1] grid


def test_candidate_ranges_ignore_cells_that_cannot_become_detections() -> None:
    config = ModelConfig(classes=["Car"])  # D = 4 + 1 + 1, SSD background, threshold 0.01
    outputs = np.zeros((1, 2 * 6, 1, 3))  # (B, K*D, h, w): 2 anchors, 3 cells
    anchor0 = outputs[0, :6]
    anchor0[:, 0, 0] = [0.5, -0.5, 0.1, 0.2, 0.0, 0.0]  # background = car: a candidate
    anchor0[:, 0, 1] = [-0.3, 0.4, -0.2, 0.1, 1.0, 0.5]  # a candidate
    anchor0[:, 0, 2] = [40, -40, 9, 9, 150, -200]  # confident background: not one
    outputs[0, 6:, 0] = [[1, 2, 3]] * 4 + [[100, 100, 100], [0, 0, 0]]  # anchor 1: none
    lo, hi = int8_graph.candidate_ranges(outputs, config)
    np.testing.assert_allclose(lo[:6], [-0.3, -0.5, -0.2, 0.1, 0.0, 0.0])
    np.testing.assert_allclose(hi[:6], [0.5, 0.4, 0.1, 0.2, 1.0, 0.5])
    np.testing.assert_allclose(lo[6:], [1, 1, 1, 1, 100, 0])  # full range kept
    np.testing.assert_allclose(hi[6:], [3, 3, 3, 3, 100, 0])


def test_float_stem_is_empty_when_the_second_conv_does_not_narrow(tmp_path, tiny_config) -> None:
    from roadsight.detect.export import export_onnx

    config = tiny_config(**{"backbone.name": "mobilenet_v2", "backbone.taps": "[c3]",
                            "backbone.batch_norm": "false"})
    path = export_onnx(build_detector(config).eval(), config_to_dict(config),
                       tmp_path / "m.onnx")
    assert int8_graph.float_stem(onnx.load(str(path))) == []


def test_int8_without_calibration_frames_is_refused(tmp_path, tiny_config) -> None:
    from roadsight.detect.export import export_onnx, quantize_int8

    config = tiny_config()
    fp32 = export_onnx(build_detector(config).eval(), config_to_dict(config), tmp_path / "m.onnx")
    with pytest.raises(RoadsightError, match="at least one frame"):
        quantize_int8(fp32, tmp_path / "q.onnx", [], (48, 96))
