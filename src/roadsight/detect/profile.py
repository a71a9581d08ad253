"""Model cost figures reported by ``detect val`` and ``bench detect``: parameters, GFLOPs, MB,
and where an ONNX model's time goes (ONNX Runtime's per-node profile)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from roadsight.detect.model import Detector


def parameter_count(model: torch.nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def size_mb(model: torch.nn.Module) -> float:
    """Size of the float32 weights (what a checkpoint's model part weighs)."""
    return sum(t.numel() * t.element_size() for t in model.state_dict().values()) / 2**20


@torch.no_grad()
def gflops(model: Detector) -> float:
    """Forward GFLOPs of the network (backbone + head) for one image at its input size,
    counted by torch's FlopCounterMode (a multiply-add counts as 2 FLOPs)."""
    height, width = model.input_size
    x = torch.rand(1, 3, height, width, device=next(model.parameters()).device)
    counter = FlopCounterMode(display=False)
    with counter:
        model.predict_raw(x)
    return counter.get_total_flops() / 1e9


def ort_session(path: Path, threads: int, profile_prefix: str | None = None):
    """A CPU session with ``threads`` intra-op threads (and no inter-op pool: batch-1 graphs
    here are one chain of convolutions)."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    if profile_prefix:
        options.enable_profiling = True
        options.profile_file_prefix = profile_prefix
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def onnx_node_times(path: Path, threads: int, runs: int, folder: Path,
                    shape: tuple[int, ...]) -> list[tuple[str, str, float]]:
    """ONNX Runtime's own per-node profile of ``runs`` runs on a random input of ``shape``:
    (node, op type, kernel ms per run), slowest first. The profile file goes to ``folder``."""
    session = ort_session(path, threads, str(folder / "profile"))
    name = session.get_inputs()[0].name
    x = np.random.default_rng(0).random(shape, dtype=np.float32)
    for _ in range(runs):
        session.run(None, {name: x})
    events = json.loads(Path(session.end_profiling()).read_text())
    total: dict[tuple[str, str], float] = {}
    for event in events:
        if event.get("cat") == "Node" and event["name"].endswith("_kernel_time"):
            key = (event["name"].removesuffix("_kernel_time"), event["args"]["op_name"])
            total[key] = total.get(key, 0.0) + event["dur"] / 1000
    return sorted(((node, op, ms / runs) for (node, op), ms in total.items()),
                  key=lambda item: -item[2])
