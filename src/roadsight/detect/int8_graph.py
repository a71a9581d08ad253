"""Rewrites of an exported detector's ONNX graph around static INT8 quantization.

``detect.export.quantize_int8`` runs them in this order, each for a cost its docstring names
(measured with ONNX Runtime 1.32's CPU kernels, squeezenet-v1 at 1248×384, one thread):

1. :func:`fold_input_normalisation` — the ImageNet mean/std step goes into the first conv.
2. :func:`float_stem` — the first conv, the pool after it and the narrowing conv after that
   stay float: ONNX Runtime's INT8 conv is slow on 3 input channels.
3. :func:`rescale_prediction_convs` — the prediction convs run INT8 with a range per output
   channel, emulated by an exact reparametrisation, because one shared 8-bit range for box
   offsets and class logits loses most of the AP.
4. :func:`float_tail` — what follows the prediction convs (reshapes, eq. 3.1 decode) stays
   float.
5. :func:`share_concat_quantization` — after quantization: the fire modules' concat copies
   bytes instead of requantizing each branch.
"""

from __future__ import annotations

import numpy as np
import onnx
import onnxruntime as ort
import torch
from onnx import helper, numpy_helper

from roadsight.detect.config import ModelConfig
from roadsight.detect.postprocess import class_scores

ACTIVATIONS = ("Relu", "Clip", "HardSwish", "HardSigmoid", "LeakyRelu", "Sigmoid")
HEAD_PREFIX = "detector.head."  # weight names of the prediction convs (detect.head)


def _consumers(graph: onnx.GraphProto) -> dict[str, list[onnx.NodeProto]]:
    found: dict[str, list[onnx.NodeProto]] = {}
    for node in graph.node:
        for name in node.input:
            found.setdefault(name, []).append(node)
    return found


def _initializer(graph: onnx.GraphProto, name: str) -> onnx.TensorProto | None:
    return next((t for t in graph.initializer if t.name == name), None)


def _constant(graph: onnx.GraphProto, name: str) -> np.ndarray | None:
    """The value of an initializer or of a Constant node's output; None for anything else."""
    tensor = _initializer(graph, name)
    if tensor is not None:
        return numpy_helper.to_array(tensor)
    node = next((n for n in graph.node if n.op_type == "Constant" and n.output[0] == name), None)
    if node is None or node.attribute[0].name != "value":
        return None
    return numpy_helper.to_array(node.attribute[0].t)


def _set_initializer(graph: onnx.GraphProto, name: str, value: np.ndarray) -> None:
    tensor = _initializer(graph, name)
    new = numpy_helper.from_array(value.astype(np.float32), name)
    if tensor is None:
        graph.initializer.append(new)
    else:
        tensor.CopyFrom(new)


def _groups(conv: onnx.NodeProto) -> int:
    return next((a.i for a in conv.attribute if a.name == "group"), 1)


def _remove_unused_constants(graph: onnx.GraphProto) -> None:
    used = {name for node in graph.node for name in node.input}
    for node in [n for n in graph.node if n.op_type == "Constant" and n.output[0] not in used]:
        graph.node.remove(node)


def prediction_convs(graph: onnx.GraphProto) -> list[onnx.NodeProto]:
    """The head's 3×3 prediction convs (one per stride), found by their weights' names."""
    return [n for n in graph.node if n.op_type == "Conv" and n.input[1].startswith(HEAD_PREFIX)]


def fold_input_normalisation(proto: onnx.ModelProto) -> bool:
    """Fold ``(images - mean) / std`` into the first conv's weights and bias; True if folded.

    ``W' = W / std`` per input channel and ``b' = b - Σ W'·mean`` are exact wherever the conv
    window lies inside the image. Where it overlaps the zero padding, the folded conv sees
    padded zeros of the *raw* image (black) where the original saw zeros of the *normalised*
    one (the mean colour): SqueezeNet V1's conv1 (3×3, stride 2, padding 1) at an even input
    size pads only its top row and left column, so 0.7% of conv1's outputs at 1248×384 differ.
    That is why the fp32 export (the parity reference, raw outputs within 1e-4 of PyTorch)
    keeps the normalisation and only the INT8 graph folds it; the INT8 AP figure in
    ``quantize_int8`` includes the fold. It saves the two full-image element-wise passes
    (Sub and Div, ~1.5 ms of ~35).
    """
    graph = proto.graph
    consumers = _consumers(graph)
    source = graph.input[0].name
    sub = next((n for n in consumers.get(source, []) if n.op_type == "Sub"), None)
    div = conv = None
    if sub is not None and len(consumers.get(sub.output[0], [])) == 1:
        div = consumers[sub.output[0]][0]
    if div is not None and div.op_type == "Div" and len(consumers.get(div.output[0], [])) == 1:
        conv = consumers[div.output[0]][0]
    if div is None or conv is None or conv.op_type != "Conv" or conv.input[0] != div.output[0]:
        return False
    mean, std = _constant(graph, sub.input[1]), _constant(graph, div.input[1])
    weight = _constant(graph, conv.input[1])
    if mean is None or std is None or weight is None or _groups(conv) != 1:
        return False
    mean, std = mean.reshape(1, -1, 1, 1), std.reshape(1, -1, 1, 1)  # (1, 3, 1, 1)
    weight = weight / std  # (O, 3, kh, kw) / per input channel
    if len(conv.input) > 2 and conv.input[2]:
        bias = _constant(graph, conv.input[2])
        if bias is None:
            return False
    else:  # a conv without bias (BatchNorm not folded into it): the fold gives it one
        bias = np.zeros(weight.shape[0], dtype=np.float32)
        del conv.input[2:]
        conv.input.append(f"{conv.name}_folded_bias")
    bias = bias - (weight * mean).sum(axis=(1, 2, 3))
    _set_initializer(graph, conv.input[1], weight)
    _set_initializer(graph, conv.input[2], bias)
    conv.input[0] = source
    graph.node.remove(sub)
    graph.node.remove(div)
    _remove_unused_constants(graph)
    return True


def _channels(graph: onnx.GraphProto, conv: onnx.NodeProto) -> tuple[int, int] | None:
    """(input, output) channels of a conv with a constant weight."""
    weight = _initializer(graph, conv.input[1])
    if weight is None:
        return None
    return weight.dims[1] * _groups(conv), weight.dims[0]


def float_stem(proto: onnx.ModelProto) -> list[str]:
    """Names of the nodes that stay float at the start: conv1, its activation and pooling, and
    the next conv with its activation — if that conv narrows the channels (SqueezeNet's fire2
    squeeze: 64 -> 16); otherwise none (the stem is quantized as a whole).

    ONNX Runtime's INT8 conv runs a 3-input-channel conv at a third of the float speed (16 vs
    7 ms for conv1 at 1248×384), and the float-to-INT8 boundary costs a layout reorder and a
    quantization pass over the tensor it falls on: after the squeeze that tensor is 16
    channels at stride 4, 16× smaller than conv1's output. A boundary right after conv1 or its
    pool is worse than none: ONNX Runtime moves the QuantizeLinear above the MaxPool, which
    then runs on uint8 NCHW, 50 ms instead of 3.
    """
    graph = proto.graph
    consumers = _consumers(graph)
    node = next((n for n in graph.node if n.op_type == "Conv"), None)
    stem: list[str] = []
    convs = 0
    while node is not None:
        if node.op_type == "Conv":
            channels = _channels(graph, node)
            if channels is None or node.input[1].startswith(HEAD_PREFIX):
                return []
            convs += 1
            narrows = channels[1] < channels[0]
            if convs == 2 and not narrows:
                return []
        elif node.op_type not in (*ACTIVATIONS, "MaxPool"):
            return []
        stem.append(node.name)
        after = consumers.get(node.output[0], [])
        if len(after) != 1:
            return stem if convs == 2 else []
        node = after[0]
        if convs == 2 and node.op_type not in ACTIVATIONS:
            return stem
    return []


def float_tail(proto: onnx.ModelProto) -> list[str]:
    """Names of the nodes after the prediction convs: the reshapes, the score/box split and
    the eq. 3.1 decode (exp), where 8-bit rounding would move boxes."""
    graph = proto.graph
    consumers = _consumers(graph)
    tail: dict[str, None] = {}  # ordered set
    stack = [c for conv in prediction_convs(graph) for c in consumers.get(conv.output[0], [])]
    while stack:
        node = stack.pop()
        if node.name not in tail:
            tail[node.name] = None
            stack.extend(c for out in node.output for c in consumers.get(out, []))
    return list(tail)


def candidate_ranges(outputs: np.ndarray, config: ModelConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per output channel (lo, hi) of a prediction conv's ``(B, K*D, h, w)`` outputs over the
    cells whose anchor can become a detection (a class score above the postprocess threshold);
    an anchor with no such cell on the calibration frames keeps its full range."""
    b, channels, h, w = outputs.shape
    d = 4 + 1 + len(config.classes)
    per_anchor = outputs.reshape(b, channels // d, d, h, w)  # (B, K*D, h, w) -> (B, K, D, h, w)
    logits = np.moveaxis(per_anchor[:, :, 4:], 2, -1)  # (B, K, 1+C, h, w) -> (B, K, h, w, 1+C)
    scores = class_scores(torch.from_numpy(logits.reshape(b, -1, d - 4)), config.loss.background)
    best = scores.max(dim=-1).values.numpy().reshape(b, -1, h, w)  # (B, K, h, w)
    candidate = best > config.postprocess.score_threshold
    lo = per_anchor.min(axis=(0, 3, 4))  # (K, D)
    hi = per_anchor.max(axis=(0, 3, 4))
    for k in range(per_anchor.shape[1]):
        if candidate[:, k].any():
            values = per_anchor[:, k].transpose(1, 0, 2, 3)[:, candidate[:, k]]  # (D, cells)
            lo[k], hi[k] = values.min(axis=1), values.max(axis=1)
    return lo.reshape(-1), hi.reshape(-1)


def rescale_prediction_convs(proto: onnx.ModelProto, calibration: list[np.ndarray],
                             config: ModelConfig, margin: float = 0.1) -> dict[str, list[dict]]:
    """Give each prediction conv an 8-bit range per output channel; returns the
    ``TensorQuantOverrides`` that pin its (rescaled) output to [-1, 1].

    A conv's INT8 output has one scale, and this one holds box offsets and class logits side by
    side, in ranges up to [-210, 5]: on one 8-bit grid that cost 36 AP on Car Moderate. So each
    channel c is reparametrised exactly, ``y' = a_c·y + b_c`` (weights and bias scaled), with
    ``a_c, b_c`` mapping the channel's calibrated range (widened by ``margin``) to [-1, 1], and a
    float ``Mul``/``Add`` after the dequantization restores ``y``. The range counts only cells
    that can become detections (:func:`candidate_ranges`): elsewhere the head emits offsets
    and logits far outside them (background at +150), which only need to saturate there.
    Measured (demo SqueezeNet V1): Car Moderate AP|R40 60.56, as with the prediction conv float
    (60.54; each channel's full range instead: 58.03); the conv itself 14 -> 5 ms at 1248×384.
    """
    graph = proto.graph
    convs = prediction_convs(graph)
    probe = onnx.ModelProto()
    probe.CopyFrom(proto)
    del probe.graph.output[:]
    probe.graph.output.extend(helper.make_tensor_value_info(c.output[0], onnx.TensorProto.FLOAT,
                                                            None) for c in convs)
    session = ort.InferenceSession(probe.SerializeToString(), providers=["CPUExecutionProvider"])
    runs = [session.run(None, {graph.input[0].name: x}) for x in calibration]
    overrides: dict[str, list[dict]] = {}
    for i, conv in enumerate(convs):
        lo, hi = candidate_ranges(np.concatenate([r[i] for r in runs]), config)
        half = np.maximum((hi - lo) / 2 * (1 + margin), 1e-3)
        mid = (hi + lo) / 2
        weight = _constant(graph, conv.input[1]) / half.reshape(-1, 1, 1, 1)
        bias = (_constant(graph, conv.input[2]) - mid) / half
        _set_initializer(graph, conv.input[1], weight)
        _set_initializer(graph, conv.input[2], bias)
        name = conv.output[0]
        scaled, unscaled = f"{name}_rescaled", f"{name}_unscaled"
        conv.output[0] = scaled
        _set_initializer(graph, f"{name}_half_range", half.reshape(1, -1, 1, 1))
        _set_initializer(graph, f"{name}_mid_range", mid.reshape(1, -1, 1, 1))
        at = list(graph.node).index(conv) + 1
        graph.node.insert(at, helper.make_node("Add", [unscaled, f"{name}_mid_range"], [name],
                                               name=f"{conv.name}_unshift"))
        graph.node.insert(at, helper.make_node("Mul", [scaled, f"{name}_half_range"],
                                               [unscaled], name=f"{conv.name}_unscale"))
        overrides[scaled] = [{"rmin": np.float32(-1.0), "rmax": np.float32(1.0)}]
    return overrides


def share_concat_quantization(proto: onnx.ModelProto) -> int:
    """Give each quantized input of a Concat the Concat output's scale and zero point; returns
    how many inputs changed.

    With equal parameters ONNX Runtime's QLinearConcat copies each input instead of
    requantizing it through a lookup table (the fire modules' concats: 5.1 -> 2.2 ms). No
    precision is lost that the consumer had: the concat output, which the next conv reads,
    already has the union of the branches' ranges (ReLU outputs, zero point 0).
    """
    graph = proto.graph
    producer = {out: node for node in graph.node for out in node.output}
    consumers = _consumers(graph)
    changed = 0
    for concat in (n for n in graph.node if n.op_type == "Concat"):
        after = consumers.get(concat.output[0], [])
        if len(after) != 1 or after[0].op_type != "QuantizeLinear":
            continue
        scale, zero_point = (_initializer(graph, name) for name in after[0].input[1:3])
        for name in concat.input:
            dq = producer.get(name)
            q = producer.get(dq.input[0]) if dq is not None else None
            if (dq is None or dq.op_type != "DequantizeLinear" or q is None
                    or q.op_type != "QuantizeLinear" or len(consumers[dq.output[0]]) != 1):
                continue
            # The pair's own parameters, used by nothing else (the quantizer names them per
            # tensor): overwrite them in place.
            if any(len(consumers[p]) != 2 for p in q.input[1:3]):
                continue
            for target, value in zip(q.input[1:3], (scale, zero_point), strict=True):
                _initializer(graph, target).CopyFrom(numpy_helper.from_array(
                    numpy_helper.to_array(value), target))
            changed += 1
    return changed
