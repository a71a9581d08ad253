"""Optional top-down fusion of the backbone's taps before the head (FPN, Lin et al. 2017).

Why: a stride-8 tap early in the trunk (SqueezeNet V1's fire5) gives small objects a fine grid
but only shallow features; FPN adds the deep tap's features, upsampled, to it, so the fine map
also knows what it looks at. The fusion is torchvision's ``FeaturePyramidNetwork``; this file
only orders the taps from the finest stride to the coarsest, as it expects (taps of one stride
keep their order in the trunk), and hands the fused maps back under the taps' names.
"""

from __future__ import annotations

from collections import OrderedDict

from torch import Tensor, nn
from torchvision.ops import FeaturePyramidNetwork

from roadsight.detect.backbones import Backbone


class TopDownFusion(nn.Module):
    """``features`` (tap -> map) -> the same taps, each fused to ``out_channels`` channels."""

    def __init__(self, backbone: Backbone, out_channels: int) -> None:
        super().__init__()
        depth = list(backbone.stages)
        self.order = sorted(backbone.taps, key=lambda t: (backbone.strides[t], depth.index(t)))
        self.fpn = FeaturePyramidNetwork([backbone.channels[t] for t in self.order],
                                         out_channels)
        self.channels = dict.fromkeys(backbone.taps, out_channels)

    def forward(self, features: dict[str, Tensor]) -> OrderedDict[str, Tensor]:
        return self.fpn(OrderedDict((tap, features[tap]) for tap in self.order))
