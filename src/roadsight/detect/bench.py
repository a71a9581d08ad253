"""``roadsight bench detect``: our presets next to peers, same machine, same input, one run.

Every network runs at batch 1 on a 1248×384 input (KITTI resolution) with random weights — we
time the network, not its accuracy — in eager PyTorch and ONNX Runtime fp32, and our presets
also as static INT8 (``detect.export.quantize_int8``). Peers: Ultralytics YOLO11n built from
its yaml (the reference every ratio is stated in: its ONNX Runtime fp32 latency) and
torchvision's SSDlite (MobileNet V3 backbone + SSDlite head). Each timed graph ends where a
user's exported model would: ours and YOLO11n's decode boxes in the graph (YOLO11n as
Ultralytics exports it, DFL included), SSDlite's stops at the raw head; score selection and NMS
are timed for nobody. Every ONNX Runtime session and the eager runs use the same thread count.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import platform
import statistics
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from roadsight.core.config import config_to_dict
from roadsight.detect.anchors import SQUEEZEDET_ANCHORS
from roadsight.detect.config import ModelConfig, load_detect_config
from roadsight.detect.export import ExportGraph, export_onnx, quantize_int8
from roadsight.detect.model import build_detector
from roadsight.detect.profile import onnx_node_times, ort_session

INPUT_HW = (384, 1248)
YOLO = "ultralytics yolo11n"
SSDLITE = "torchvision ssdlite320_mobilenet_v3_large"
EAGER, ORT_FP32, ORT_INT8 = "eager", "onnxruntime fp32", "onnxruntime int8"


@dataclass
class Latency:
    """Median per-image wall time, and median process CPU time (all threads) of the same runs:
    the CPU figure is what other processes on a shared machine do not inflate."""

    wall_ms: float
    cpu_ms: float


@dataclass
class BenchRow:
    """One network in one runtime; ``latency`` None: not measured (``note`` says why)."""

    network: str
    runtime: str
    params_m: float
    latency: Latency | None
    note: str = ""


@dataclass
class BenchResult:
    rows: list[BenchRow]
    profiled: str = ""  # "network / runtime" of the profiled row
    profile: list[tuple[str, str, float]] | None = None  # (node, op type, ms per run)


def measure(run: Callable[[], object], repeats: int, warmup: int = 2) -> Latency:
    for _ in range(warmup):
        run()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run()
        wall.append((time.perf_counter() - t0) * 1000)
        cpu.append((time.process_time() - c0) * 1000)
    return Latency(statistics.median(wall), statistics.median(cpu))


def ort_latency(path: Path, repeats: int, threads: int) -> Latency:
    session = ort_session(path, threads)
    name = session.get_inputs()[0].name
    x = np.random.default_rng(0).random((1, 3, *INPUT_HW), dtype=np.float32)
    return measure(lambda: session.run(None, {name: x}), repeats)


def eager_latency(net: nn.Module, repeats: int) -> Latency:
    x = torch.rand(1, 3, *INPUT_HW)
    with torch.no_grad():
        return measure(lambda: net(x), repeats)


def _export_plain(module: nn.Module, path: Path) -> Path:
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module, (torch.rand(1, 3, *INPUT_HW),), str(path),
                          input_names=["images"], opset_version=17, dynamo=False)
    return path


def _params_m(module: nn.Module) -> float:
    return sum(p.numel() for p in module.parameters()) / 1e6


def bench_config(name: str) -> ModelConfig:
    """The preset's model at 1248×384. Presets whose anchors come from k-means on a data set
    (``anchors: null``) get SqueezeDet's shapes, as many as they ask for: the count of anchors
    sets the cost of the network, their shapes do not."""
    config = load_detect_config(name).model
    config.input_size = [INPUT_HW[1], INPUT_HW[0]]
    if config.anchors is None:
        config.anchors = [list(SQUEEZEDET_ANCHORS[i % len(SQUEEZEDET_ANCHORS)])
                          for i in range(config.anchors_k)]
    return config


def bench_preset(name: str, config: ModelConfig, repeats: int, threads: int, folder: Path,
                 int8: bool, calibration: list[np.ndarray]) -> list[tuple[BenchRow, Path | None]]:
    model = build_detector(config, weights=None).eval()
    params = _params_m(model)
    rows: list[tuple[BenchRow, Path | None]] = [
        (BenchRow(name, EAGER, params, eager_latency(ExportGraph(model), repeats)), None)]
    path = export_onnx(model, config_to_dict(config), folder / f"{name}.onnx")
    rows.append((BenchRow(name, ORT_FP32, params, ort_latency(path, repeats, threads)), path))
    if int8:
        q = quantize_int8(path, folder / f"{name}.int8.onnx", calibration, model.input_size)
        rows.append((BenchRow(name, ORT_INT8, params, ort_latency(q, repeats, threads)), q))
    return rows


class SSDliteNetwork(nn.Module):
    """SSDlite's backbone and head (what our ONNX graph corresponds to)."""

    def __init__(self, ssd: nn.Module) -> None:
        super().__init__()
        self.ssd = ssd

    def forward(self, images: torch.Tensor):
        features = list(self.ssd.backbone(images).values())
        out = self.ssd.head(features)
        return out["bbox_regression"], out["cls_logits"]


def load_ssdlite() -> nn.Module:
    from torchvision.models.detection import ssdlite320_mobilenet_v3_large

    return SSDliteNetwork(ssdlite320_mobilenet_v3_large(weights=None, weights_backbone=None))


@contextlib.contextmanager
def _ultralytics_offline(folder: Path) -> Iterator[None]:
    """Ultralytics writes a settings file into the user's config folder on import (and says so
    on stdout) and may look things up online: point the first at our scratch folder, quieten
    it, and switch the online look-ups off."""
    keys = ("YOLO_CONFIG_DIR", "YOLO_OFFLINE", "YOLO_VERBOSE")
    saved = {key: os.environ.get(key) for key in keys}
    os.environ.update(YOLO_CONFIG_DIR=str(folder / "ultralytics"), YOLO_OFFLINE="1",
                      YOLO_VERBOSE="False")
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def load_yolo11n(folder: Path) -> nn.Module | None:
    """YOLO11n from the yaml shipped inside ultralytics (random weights, nothing downloaded),
    with its head in export mode — the graph ``yolo export format=onnx`` writes, boxes decoded;
    None when ultralytics is not installed."""
    if importlib.util.find_spec("ultralytics") is None:
        return None
    with _ultralytics_offline(folder):
        from ultralytics.nn.modules.head import Detect
        from ultralytics.nn.tasks import DetectionModel

        net = DetectionModel("yolo11n.yaml", verbose=False).eval()
    for module in net.modules():
        if isinstance(module, Detect):
            module.export, module.format = True, "onnx"
    return net


def bench_peer(name: str, net: nn.Module | None, repeats: int, threads: int, folder: Path,
               note: str) -> list[tuple[BenchRow, Path | None]]:
    if net is None:
        return [(BenchRow(name, runtime, 0.0, None, note="not installed (pip install -e .[bench])"),
                 None) for runtime in (EAGER, ORT_FP32)]
    net = net.eval()
    params = _params_m(net)
    path = _export_plain(net, folder / f"{name.split()[-1]}.onnx")
    return [(BenchRow(name, EAGER, params, eager_latency(net, repeats), note), None),
            (BenchRow(name, ORT_FP32, params, ort_latency(path, repeats, threads), note), path)]


def machine(threads: int) -> str:
    import onnxruntime

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
            f"{threads} threads for torch and every onnxruntime session, "
            f"torch {torch.__version__}, onnxruntime {onnxruntime.__version__}, "
            f"Python {platform.python_version()}, load average {os.getloadavg()[0]:.1f} "
            f"at the end (other processes share the CPUs)")


def run_bench(presets: list[str], repeats: int, int8: bool, peers: bool,
              calibration: list[np.ndarray], progress: Callable[[str], None], threads: int = 2,
              profile: bool = False,
              yolo_loader: Callable[[Path], nn.Module | None] = load_yolo11n) -> BenchResult:
    """Time everything in one process; with ``profile``, also profile our fastest ONNX row."""
    configs = {name: bench_config(name) for name in presets}  # a bad name fails before timing
    saved_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    measured: list[tuple[BenchRow, Path | None]] = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            if peers:
                progress("yolo11n")
                measured += bench_peer(YOLO, yolo_loader(folder), repeats, threads, folder,
                                       "from its yaml, boxes decoded")
                progress("ssdlite")
                measured += bench_peer(SSDLITE, load_ssdlite(), repeats, threads, folder,
                                       "backbone + head")
            for name, config in configs.items():
                progress(name)
                measured += bench_preset(name, config, repeats, threads, folder, int8,
                                         calibration)
            result = BenchResult([row for row, _ in measured])
            onnx_rows = [(row, path) for row, path in measured
                         if path and row.latency and row.network not in (YOLO, SSDLITE)]
            if profile and onnx_rows:
                row, path = min(onnx_rows, key=lambda item: item[0].latency.wall_ms)
                progress(f"profiling {row.network} / {row.runtime}")
                result.profiled = f"{row.network} / {row.runtime}"
                result.profile = onnx_node_times(path, threads, repeats, folder,
                                                 (1, 3, *INPUT_HW))
    finally:
        torch.set_num_threads(saved_threads)
    return result


def reference_of(rows: list[BenchRow]) -> BenchRow | None:
    """YOLO11n's ONNX Runtime fp32 row, the unit of every ratio; None if it was not measured."""
    return next((r for r in rows if r.network == YOLO and r.runtime == ORT_FP32 and r.latency),
                None)


def format_rows(rows: list[BenchRow]) -> str:
    """One line per network and runtime: wall ms, CPU ms, FPS, ratio to the reference."""
    reference = reference_of(rows)
    lines = [f"{'network':<42}{'runtime':<18}{'Mparam':>7}{'wall ms':>10}{'cpu ms':>9}"
             f"{'FPS':>8}{'ratio':>8}  note"]
    for r in rows:
        if r.latency is None:
            cells = f"{'-':>10}{'-':>9}{'-':>8}{'-':>8}"
        else:
            ratio = (f"{r.latency.wall_ms / reference.latency.wall_ms:7.2f}x" if reference
                     else f"{'-':>8}")
            cells = (f"{r.latency.wall_ms:10.1f}{r.latency.cpu_ms:9.1f}"
                     f"{1000 / r.latency.wall_ms:8.1f}{ratio}")
        lines.append(f"{r.network:<42}{r.runtime:<18}{r.params_m:7.2f}{cells}  {r.note}".rstrip())
    if reference:
        lines.append(f"ratio: wall latency / {YOLO} {ORT_FP32} "
                     f"({reference.latency.wall_ms:.1f} ms); below 1 is faster")
    else:
        lines.append(f"ratio: not available ({YOLO} {ORT_FP32} was not measured)")
    return "\n".join(lines)


def format_profile(result: BenchResult, top: int = 12) -> str:
    """The profiled row's time by operator type, then its slowest nodes."""
    assert result.profile is not None
    total = sum(ms for _, _, ms in result.profile)
    by_op: dict[str, float] = {}
    for _, op, ms in result.profile:
        by_op[op] = by_op.get(op, 0.0) + ms
    lines = [f"profile of {result.profiled}: {total:.1f} ms of kernels per run (onnxruntime "
             "profiler, which slows a run a little)", "by operator type:"]
    lines += [f"  {op:<30}{ms:8.2f} ms {100 * ms / total:5.1f}%"
              for op, ms in sorted(by_op.items(), key=lambda item: -item[1])[:top]]
    lines.append("slowest nodes:")
    lines += [f"  {node[:70]:<72}{op:<22}{ms:7.2f} ms {100 * ms / total:5.1f}%"
              for node, op, ms in result.profile[:top]]
    return "\n".join(lines)
