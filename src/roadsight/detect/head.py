"""Prediction head: one 3×3 convolution per stride, K × (4 + 1 + classes) outputs per cell.

Taps that share a stride are concatenated channel-wise into one prediction conv (they cover
the same grid); taps at different strides get their own conv and their own anchor shapes.
Per anchor the head predicts 4 box offsets (eq. 3.1) and ``1 + classes`` scores: column 0 is
the background logit (SSD) or the objectness logit (SqueezeDet), columns 1.. the classes.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


def group_taps_by_stride(taps: list[str], strides: dict[str, int]) -> list[list[str]]:
    """``["conv6", "conv5_3", "conv4_3"]`` -> ``[["conv6", "conv5_3"], ["conv4_3"]]``."""
    groups: dict[int, list[str]] = {}
    for tap in taps:
        groups.setdefault(strides[tap], []).append(tap)
    return list(groups.values())


class PredictionHead(nn.Module):
    """Maps backbone taps to per-anchor box offsets and score logits.

    Args:
        groups: tap names per prediction map (same stride within a group).
        channels: channel count of each tap.
        anchors_per_cell: K for each group (from the anchor grid).
        num_classes: object classes, background excluded.
        dropout: dropout before each prediction conv (SqueezeDet uses 0.5 after fire11).
        column0_bias: initial bias of column 0 (background or objectness logit), chosen by the
            detector so training starts from "nothing here" instead of a flood of confident
            false positives (RetinaNet's prior trick).
    """

    def __init__(self, groups: list[list[str]], channels: dict[str, int],
                 anchors_per_cell: list[int], num_classes: int, dropout: float = 0.0,
                 column0_bias: float = 0.0) -> None:
        super().__init__()
        self.groups = groups
        self.num_outputs = 4 + 1 + num_classes
        self.dropout = nn.Dropout(dropout) if dropout > 0 else nn.Identity()
        self.convs = nn.ModuleList()
        for taps, k in zip(groups, anchors_per_cell, strict=True):
            conv = nn.Conv2d(sum(channels[t] for t in taps), k * self.num_outputs, 3, padding=1)
            nn.init.normal_(conv.weight, std=0.01)
            nn.init.zeros_(conv.bias)
            with torch.no_grad():
                conv.bias.view(k, self.num_outputs)[:, 4] = column0_bias
            self.convs.append(conv)

    def forward(self, features: dict[str, Tensor]) -> tuple[Tensor, Tensor, list[tuple[int, int]]]:
        """Returns deltas ``(N, A, 4)``, logits ``(N, A, 1 + C)`` and each map's ``(h, w)``."""
        outputs, sizes = [], []
        for taps, conv in zip(self.groups, self.convs, strict=True):
            x = torch.cat([features[t] for t in taps], dim=1)  # same grid: stack channels
            y = conv(self.dropout(x))
            n, _, h, w = y.shape
            # (N, K*D, h, w) -> (N, h, w, K*D) -> (N, h*w*K, D)
            outputs.append(y.permute(0, 2, 3, 1).reshape(n, -1, self.num_outputs))
            sizes.append((h, w))
        out = torch.cat(outputs, dim=1)
        return out[..., :4], out[..., 4:], sizes
