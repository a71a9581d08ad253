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
from roadsight.detect.predictor import CONFIG_KEY, config_from_metadata, to_input


class ExportGraph(nn.Module):
    """What goes into the ONNX file: the detector up to decoded boxes."""

    def __init__(self, detector: Detector) -> None:
        super().__init__()
        self.detector = detector

    def forward(self, images: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        deltas, logits, anchors = self.detector.predict_raw(images)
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


def quantize_int8(fp32_path: str | Path, out: str | Path, calibration: list[np.ndarray],
                  input_size: tuple[int, int]) -> Path:
    """Static INT8 calibrated on ``calibration`` RGB frames; returns ``out`` (written atomically).

    QDQ format (what ONNX Runtime's CPU kernels are optimised for), int8 per-channel weights,
    uint8 activations with MinMax ranges, every operator after the float stem quantized
    (Conv, and also the fire modules' Concat and the MaxPools, so activations stay int8
    between convolutions instead of being dequantized around each one, and the prediction
    convs), with the graph rewrites of ``detect.int8_graph``: normalisation folded into conv1,
    a float stem, prediction convs with a range per output channel, a float decode, byte-copy
    concats. squeezenet-v1 at 1248x384, one thread, process CPU time in one run: 54.4 -> 35.1
    ms, 0.66x -> 0.43x YOLO11n's fp32 (82.5 ms).
    Measured with the CLI on the demo's trained SqueezeNet V1 (624x192, 16 calibration frames,
    90 synthetic val frames), Car AP|R40 easy/moderate/hard: fp32 66.65/60.99/55.33, INT8
    66.57/60.76/54.34; before the rewrites (prediction conv float) 66.26/61.30/55.63, and with
    one 8-bit range on the prediction conv's output 35.73/25.12/24.32.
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
    onnx = _onnx()
    from roadsight.detect import int8_graph  # imports onnx and onnxruntime, checked above

    inputs = [to_input([rgb], input_size).numpy() for rgb in calibration]

    class Frames(CalibrationDataReader):
        def __init__(self) -> None:
            self.items = iter([{"images": x} for x in inputs])

        def get_next(self):
            return next(self.items, None)

    source = onnx.load(str(fp32_path))
    config = config_from_metadata({e.key: e.value for e in source.metadata_props}, fp32_path)
    graph = copy.deepcopy(source)
    int8_graph.fold_input_normalisation(graph)
    overrides = int8_graph.rescale_prediction_convs(graph, inputs, config)
    excluded = int8_graph.float_stem(graph) + int8_graph.float_tail(graph)
    with tempfile.TemporaryDirectory() as tmp:
        rewritten, target = Path(tmp) / "fp32.onnx", Path(tmp) / "int8.onnx"
        onnx.save(graph, str(rewritten))
        quantize_static(str(rewritten), str(target), Frames(), quant_format=QuantFormat.QDQ,
                        per_channel=True, activation_type=QuantType.QUInt8,
                        weight_type=QuantType.QInt8, calibrate_method=CalibrationMethod.MinMax,
                        nodes_to_exclude=excluded,
                        extra_options={"TensorQuantOverrides": overrides})
        proto = onnx.load(str(target))
    int8_graph.share_concat_quantization(proto)
    del proto.metadata_props[:]
    proto.metadata_props.extend(source.metadata_props)
    atomic_write_bytes(out, proto.SerializeToString())
    return Path(out)
