"""Speed of the chapter-5 models: live ``step()`` latency and training throughput.

Target (issue 6): <= 1 ms per ``step()`` for the simulator-CNN models on one core. Measured on
a simulator-sized frame (160x320, resized by ``step`` exactly as in live driving) and on a
frame already at the model's size (the model alone).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from roadsight.drive.backbones import BackboneConfig
from roadsight.drive.models import TABLE_ROWS, ModelConfig, build_model, frames_to_tensor


@dataclass(frozen=True)
class SpeedRow:
    label: str
    backbone: str
    parameters: int
    step_ms_raw: float  # step() on a 160x320 frame, resize included
    step_ms_sized: float  # step() on a frame already at frame_size
    train_frames_per_s: float


def _time(fn, repeats: int) -> float:
    fn()  # warm-up
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def bench_drive(backbones: tuple[str, ...] = ("sim", "pilotnet"), repeats: int = 200,
                train_steps: int = 5, threads: int = 1) -> list[SpeedRow]:
    """One row per (Table 5.1 architecture, backbone)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        return _bench(backbones, repeats, train_steps)
    finally:
        torch.set_num_threads(previous)


def _backbone_config(name: str) -> BackboneConfig:
    """The shipped default for the simulator CNN (configs/drive/sim.yaml: motion input and the
    correlation layer); plain defaults for the others."""
    if name != "sim":
        return BackboneConfig(name=name, weights=None)
    from roadsight.core.config import load_config
    from roadsight.drive.config import SIM_PRESET, DriveConfig

    return load_config(DriveConfig, SIM_PRESET).model.backbone


def _bench(backbones: tuple[str, ...], repeats: int, train_steps: int) -> list[SpeedRow]:
    rng = np.random.default_rng(0)
    raw = rng.integers(0, 255, (160, 320, 3), dtype=np.uint8)
    rows = []
    for backbone in backbones:
        for label, arch, feedback, *_ in TABLE_ROWS:
            config = ModelConfig(arch=arch, feedback=feedback,
                                 backbone=_backbone_config(backbone))
            model = build_model(config).eval()
            sized = rng.integers(0, 255, (*config.frame_size, 3), dtype=np.uint8)
            reps = repeats if backbone != "vgg16" else max(3, repeats // 50)
            step_raw = _time(lambda m=model: m.step(raw), reps)
            step_sized = _time(lambda m=model, f=sized: m.step(f), reps)
            model.train()
            optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad])
            frames = frames_to_tensor(rng.integers(0, 255, (4, 10, *config.frame_size, 3),
                                                   dtype=np.uint8))
            target = torch.zeros(4, 10, 2)

            def train_step(m=model, o=optimizer, x=frames, y=target) -> None:
                loss = (m(x, y) - y).pow(2).mean()
                o.zero_grad()
                loss.backward()
                o.step()

            per_step = _time(train_step, train_steps)
            rows.append(SpeedRow(label, backbone, sum(p.numel() for p in model.parameters()),
                                 step_raw * 1e3, step_sized * 1e3, 40 / per_step))
    return rows


def format_speed(rows: list[SpeedRow], threads: int) -> str:
    head = (f"{'architecture':<16} {'backbone':<9} {'params':>9} {'step ms (160x320)':>18} "
            f"{'step ms (sized)':>16} {'train frames/s':>15}")
    lines = [f"torch {torch.__version__}, {threads} thread(s)", head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r.label:<16} {r.backbone:<9} {r.parameters:>9} {r.step_ms_raw:>18.3f} "
                     f"{r.step_ms_sized:>16.3f} {r.train_frames_per_s:>15.0f}")
    return "\n".join(lines)
