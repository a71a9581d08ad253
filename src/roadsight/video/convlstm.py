"""LSTM-SSD's Bottleneck ConvLSTM on the detector's feature map (Liu & Zhu, CVPR 2018).

The modern comparison to chapter 4's slot LSTM: instead of refining detections, a recurrent
convolution runs over the tap that feeds the prediction head, so temporal context reaches
every anchor. Bottleneck: the input map and the previous hidden map are first squeezed by one
3×3 conv to ``bottleneck`` channels, and the four gates are computed from that (cheaper than
gates on the concatenation). Output = input + 1×1 projection of h, with the projection
starting at zero, so the untrained model reproduces the detector exactly (as the slot LSTM).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class BottleneckConvLSTM(nn.Module):
    """Recurrent residual on a (B, C, h, w) feature map; state (h, c) of (B, hidden, h, w)."""

    def __init__(self, channels: int, hidden: int = 64, bottleneck: int = 64) -> None:
        super().__init__()
        self.hidden = hidden
        self.squeeze = nn.Sequential(
            nn.Conv2d(channels + hidden, bottleneck, 3, padding=1), nn.ReLU())
        self.gates = nn.Conv2d(bottleneck, 4 * hidden, 3, padding=1)
        self.project = nn.Conv2d(hidden, channels, 1)
        nn.init.zeros_(self.project.weight)
        nn.init.zeros_(self.project.bias)

    def forward(self, x: Tensor, state: tuple[Tensor, Tensor] | None,
                ) -> tuple[Tensor, tuple[Tensor, Tensor]]:
        if state is None or state[0].shape[-2:] != x.shape[-2:]:
            zeros = x.new_zeros(x.shape[0], self.hidden, *x.shape[-2:])
            state = (zeros, zeros)
        h, c = state
        i, f, o, g = self.gates(self.squeeze(torch.cat([x, h], dim=1))).chunk(4, dim=1)
        # eq. 4.1-4.6 with convolutions in place of matrix products
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return x + self.project(h), (h, c)
