"""Model cost figures reported by ``detect val`` and ``bench detect``: parameters, GFLOPs, MB."""

from __future__ import annotations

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
        model.raw(x)
    return counter.get_total_flops() / 1e9
