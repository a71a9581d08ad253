"""``roadsight bench detect``: our presets next to peers, same machine, same input, one run.

Every network runs at batch 1 on a 1248×384 input (KITTI resolution), eager PyTorch and ONNX
Runtime (fp32, and static INT8 when asked), with random weights: we time the network, not its
accuracy. Peers: torchvision's SSDlite (MobileNet V3 backbone + SSDlite head, its
``fixed_size`` set to KITTI resolution) and, when installed, Ultralytics YOLO11n from its yaml.
For every runtime the timed graph ends where ours does — raw head outputs (ours also decodes
boxes); score selection and NMS are not timed for anyone.
"""

from __future__ import annotations

import importlib.util
import os
import platform
import statistics
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from roadsight.core.config import config_to_dict
from roadsight.detect.config import load_detect_config
from roadsight.detect.export import ExportGraph, export_onnx, quantize_int8
from roadsight.detect.model import build_detector

INPUT_HW = (384, 1248)


@dataclass
class BenchRow:
    """Median milliseconds per image of one network in each runtime (None: not measured)."""

    name: str
    params_m: float
    eager_ms: float | None
    ort_ms: float | None
    int8_ms: float | None = None
    note: str = ""


def median_ms(run: Callable[[], object], repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        run()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        times.append((time.perf_counter() - t0) * 1000)
    return statistics.median(times)


def _ort_ms(path: Path, repeats: int, threads: int) -> float:
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    x = np.random.default_rng(0).random((1, 3, *INPUT_HW), dtype=np.float32)
    return median_ms(lambda: session.run(None, {name: x}), repeats)


def _export_plain(module: nn.Module, path: Path) -> None:
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module, (torch.rand(1, 3, *INPUT_HW),), str(path),
                          input_names=["images"], opset_version=17, dynamo=False)


def bench_preset(name: str, repeats: int, threads: int, folder: Path, int8: bool,
                 calibration: list[np.ndarray]) -> BenchRow:
    config = load_detect_config(name).model
    config.input_size = [INPUT_HW[1], INPUT_HW[0]]
    model = build_detector(config, weights=None).eval()
    x = torch.rand(1, 3, *INPUT_HW)
    graph = ExportGraph(model)
    with torch.no_grad():
        eager = median_ms(lambda: graph(x), repeats)
    path = export_onnx(model, config_to_dict(config), folder / f"{name}.onnx")
    ort_ms = _ort_ms(path, repeats, threads)
    int8_ms = None
    if int8:
        q = quantize_int8(path, folder / f"{name}.int8.onnx", calibration, model.input_size)
        int8_ms = _ort_ms(q, repeats, threads)
    params = sum(p.numel() for p in model.parameters()) / 1e6
    return BenchRow(name, params, eager, ort_ms, int8_ms)


class _SSDliteNetwork(nn.Module):
    """SSDlite's backbone and head (what our ONNX graph corresponds to)."""

    def __init__(self, ssd: nn.Module) -> None:
        super().__init__()
        self.ssd = ssd

    def forward(self, images: torch.Tensor):
        features = list(self.ssd.backbone(images).values())
        out = self.ssd.head(features)
        return out["bbox_regression"], out["cls_logits"]


def bench_ssdlite(repeats: int, threads: int, folder: Path) -> BenchRow:
    from torchvision.models.detection import ssdlite320_mobilenet_v3_large

    ssd = ssdlite320_mobilenet_v3_large(weights=None, weights_backbone=None).eval()
    net = _SSDliteNetwork(ssd).eval()
    x = torch.rand(1, 3, *INPUT_HW)
    with torch.no_grad():
        eager = median_ms(lambda: net(x), repeats)
    _export_plain(net, folder / "ssdlite.onnx")
    params = sum(p.numel() for p in ssd.parameters()) / 1e6
    return BenchRow("torchvision ssdlite320_mobilenet_v3_large", params, eager,
                    _ort_ms(folder / "ssdlite.onnx", repeats, threads),
                    note="backbone + head at 1248x384")


def bench_yolo(repeats: int, threads: int, folder: Path) -> BenchRow:
    if importlib.util.find_spec("ultralytics") is None:
        return BenchRow("ultralytics yolo11n", 0.0, None, None,
                        note="not installed (pip install ultralytics)")
    from ultralytics import YOLO

    net = YOLO("yolo11n.yaml").model.eval()
    x = torch.rand(1, 3, *INPUT_HW)
    with torch.no_grad():
        eager = median_ms(lambda: net(x), repeats)
    _export_plain(net, folder / "yolo11n.onnx")
    params = sum(p.numel() for p in net.parameters()) / 1e6
    return BenchRow("ultralytics yolo11n", params, eager,
                    _ort_ms(folder / "yolo11n.onnx", repeats, threads), note="from its yaml")


def machine() -> str:
    import onnxruntime

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
            f"torch {torch.__version__} ({torch.get_num_threads()} threads), "
            f"onnxruntime {onnxruntime.__version__}, Python {platform.python_version()}, "
            f"load average {os.getloadavg()[0]:.1f} (other processes share the CPUs)")


def run_bench(presets: list[str], repeats: int, int8: bool, peers: bool,
              calibration: list[np.ndarray], progress: Callable[[str], None]) -> list[BenchRow]:
    threads = torch.get_num_threads()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name in presets:
            progress(name)
            rows.append(bench_preset(name, repeats, threads, folder, int8, calibration))
        if peers:
            progress("ssdlite")
            rows.append(bench_ssdlite(repeats, threads, folder))
            progress("yolo11n")
            rows.append(bench_yolo(repeats, threads, folder))
    return rows


def format_rows(rows: list[BenchRow]) -> str:
    """Table with ms, FPS and the ratio to the reference peer's ONNX Runtime fp32 latency."""
    reference = next((r for r in rows if r.name.startswith("ultralytics") and r.ort_ms), None) \
        or next((r for r in rows if r.name.startswith("torchvision") and r.ort_ms), None)

    def cell(ms: float | None) -> str:
        if ms is None:
            return f"{'-':>17}"
        ratio = f" {ms / reference.ort_ms:4.2f}x" if reference else ""
        return f"{ms:7.1f} ms{ratio:>7}"

    lines = [f"{'network':<44}{'Mparam':>7}  {'eager':>17}  {'onnxruntime fp32':>17}  "
             f"{'onnxruntime int8':>17}  best FPS"]
    for r in rows:
        measured = [ms for ms in (r.eager_ms, r.ort_ms, r.int8_ms) if ms]
        fps = f"{1000 / min(measured):7.1f}" if measured else "      -"
        lines.append(f"{r.name:<44}{r.params_m:7.2f}  {cell(r.eager_ms)}  {cell(r.ort_ms)}  "
                     f"{cell(r.int8_ms)}  {fps}  {r.note}")
    if reference:
        lines.append(f"ratios: latency / {reference.name} onnxruntime fp32 "
                     f"({reference.ort_ms:.1f} ms); below 1 is faster")
    return "\n".join(lines)
