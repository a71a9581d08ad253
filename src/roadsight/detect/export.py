"""ONNX export (fp32, optional static INT8) of a trained detector.

The graph: input ``images`` float ``B×3×H×W`` in [0, 1] at the trained resolution (dynamic
batch), normalisation, backbone, head and eq. 3.1 decoding inside; outputs ``deltas`` (B, A, 4)
and ``logits`` (B, A, 1+C) — the raw head, for parity checks — and ``boxes`` (B, A, 4) in input
pixels. Score selection and per-class NMS stay *outside* the graph, in
``detect.postprocess`` (shared with the PyTorch path): ONNX's NonMaxSuppression is not
per-class batched and varies between runtimes, so keeping NMS in one place keeps the two
runtimes' detections identical. The model config travels in the file's metadata.
"""

from __future__ import annotations

import copy
import io
import json
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import RoadsightError
from roadsight.detect.model import Detector
from roadsight.detect.predictor import CONFIG_KEY, to_input


class ExportGraph(nn.Module):
    """What goes into the ONNX file: the detector up to decoded boxes."""

    def __init__(self, detector: Detector) -> None:
        super().__init__()
        self.detector = detector

    def forward(self, images: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        deltas, logits, anchors = self.detector.raw(images)
        return deltas, logits, self.detector.decode(deltas, anchors)


def _onnx():
    try:
        import onnx
    except ImportError:
        raise RoadsightError("ONNX export needs the onnx package (pip install onnx)") from None
    return onnx


def export_onnx(model: Detector, model_config: dict, out: str | Path, opset: int = 17) -> Path:
    """Write ``out`` (atomically) and return it."""
    onnx = _onnx()
    # A copy: the TorchScript exporter folds BatchNorm into the convolutions in place.
    graph = ExportGraph(copy.deepcopy(model).eval().cpu())
    height, width = model.input_size
    example = torch.rand(1, 3, height, width)
    buffer = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        # The tracer warns that shapes become constants: intended, H and W are fixed.
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        torch.onnx.export(graph, (example,), buffer, input_names=["images"],
                          output_names=["deltas", "logits", "boxes"], opset_version=opset,
                          dynamic_axes={name: {0: "batch"} for name in
                                        ("images", "deltas", "logits", "boxes")},
                          dynamo=False)
    proto = onnx.load_from_string(buffer.getvalue())
    entry = proto.metadata_props.add()
    entry.key, entry.value = CONFIG_KEY, json.dumps(model_config)
    atomic_write_bytes(out, proto.SerializeToString())
    return Path(out)


def float_tail(proto) -> list[str]:
    """Names of the nodes that stay float in INT8: the prediction convs and all after them.

    The prediction convs' output holds box offsets and class logits side by side in one tensor,
    and 8 bits on that shared range cost 36 AP on Car Moderate (trained SqueezeNet V1, synthetic
    val split); after it come the reshapes and the eq. 3.1 decode (exp), where rounding moves
    boxes. Keeping the tail float costs about a fifth of the INT8 latency at 1248x384.
    """
    heads = [node for node in proto.graph.node if node.op_type == "Conv"
             and node.input[1].startswith("detector.head.")]
    consumers: dict[str, list] = {}
    for node in proto.graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    tail: dict[str, None] = {}  # ordered set
    stack = list(heads)
    while stack:
        node = stack.pop()
        if node.name not in tail:
            tail[node.name] = None
            stack.extend(c for out in node.output for c in consumers.get(out, []))
    return list(tail)


def quantize_int8(fp32_path: str | Path, out: str | Path, calibration: list[np.ndarray],
                  input_size: tuple[int, int]) -> Path:
    """Static INT8 calibrated on ``calibration`` RGB frames; returns ``out`` (written atomically).

    QDQ format (what ONNX Runtime's CPU kernels are optimised for), int8 per-channel weights,
    uint8 activations with MinMax ranges, every operator of the trunk quantized (Conv, and also
    the fire modules' Concat and the MaxPools, so activations stay int8 between convolutions
    instead of being dequantized around each one), and :func:`float_tail` kept float.
    Measured on a trained SqueezeNet V1 (624x192, 90 synthetic val frames): Car Moderate AP|R40
    60.99 fp32 -> 60.92 INT8; convolutions alone quantized, with the head: 25.12.
    """
    try:
        from onnxruntime.quantization import (
            CalibrationDataReader,
            CalibrationMethod,
            QuantFormat,
            QuantType,
            quantize_static,
        )
    except ImportError:
        raise RoadsightError("INT8 export needs onnxruntime (pip install onnxruntime)") from None
    if not calibration:
        raise RoadsightError("INT8 calibration needs at least one frame")

    class Frames(CalibrationDataReader):
        def __init__(self) -> None:
            self.items = iter([{"images": to_input([rgb], input_size).numpy()}
                               for rgb in calibration])

        def get_next(self):
            return next(self.items, None)

    onnx = _onnx()
    source = onnx.load(str(fp32_path))
    with tempfile.TemporaryDirectory() as tmp:
        target = Path(tmp) / "int8.onnx"
        quantize_static(str(fp32_path), str(target), Frames(), quant_format=QuantFormat.QDQ,
                        per_channel=True, activation_type=QuantType.QUInt8,
                        weight_type=QuantType.QInt8, calibrate_method=CalibrationMethod.MinMax,
                        nodes_to_exclude=float_tail(source))
        proto = onnx.load(str(target))
    del proto.metadata_props[:]
    proto.metadata_props.extend(source.metadata_props)
    atomic_write_bytes(out, proto.SerializeToString())
    return Path(out)
