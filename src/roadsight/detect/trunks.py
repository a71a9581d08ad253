"""The trunks torchvision does not ship as-is: SqueezeDet's SqueezeNets and MobileNet V1.

SqueezeNet V1 is torchvision's ``squeezenet1_1`` layout plus two fire modules (fire10, fire11)
as in SqueezeDet: fire6…fire11 all at stride 16. SqueezeNet V2 is ``squeezenet1_0`` plus
fire10, fire11 as in SqueezeDet+: fire5…fire8 at stride 8, fire9…fire11 at stride 16; ``wide``
gives SqueezeDet+'s wider squeeze layers. ImageNet weights load into conv1…fire9 from
torchvision's weights API; fire10/fire11 (and BatchNorm, when asked for) start from scratch.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torchvision.ops.misc import Conv2dNormActivation

from roadsight.core.errors import RoadsightError
from roadsight.detect.backbones import Stage, pretrained_state, state_dict_file


class Fire(nn.Module):
    """SqueezeNet's fire module: 1×1 squeeze, then 1×1 and 3×3 expands concatenated."""

    def __init__(self, inplanes: int, squeeze: int, expand1x1: int, expand3x3: int,
                 batch_norm: bool) -> None:
        super().__init__()
        self.squeeze = self._unit(inplanes, squeeze, 1, batch_norm)
        self.expand1x1 = self._unit(squeeze, expand1x1, 1, batch_norm)
        self.expand3x3 = self._unit(squeeze, expand3x3, 3, batch_norm)

    @staticmethod
    def _unit(cin: int, cout: int, k: int, batch_norm: bool) -> nn.Sequential:
        layers: list[nn.Module] = [nn.Conv2d(cin, cout, k, padding=k // 2)]
        if batch_norm:
            layers.append(nn.BatchNorm2d(cout))
        layers.append(nn.ReLU(inplace=True))
        return nn.Sequential(*layers)

    def forward(self, x: Tensor) -> Tensor:
        s = self.squeeze(x)
        return torch.cat([self.expand1x1(s), self.expand3x3(s)], 1)


# (name, squeeze, expand, max-pool before it); expand = each of the 1×1 and 3×3 branches.
_V1_FIRES = [("fire2", 16, 64, True), ("fire3", 16, 64, False), ("fire4", 32, 128, True),
             ("fire5", 32, 128, False), ("fire6", 48, 192, True), ("fire7", 48, 192, False),
             ("fire8", 64, 256, False), ("fire9", 64, 256, False),
             ("fire10", 96, 384, False), ("fire11", 96, 384, False)]
_V2_FIRES = [("fire2", 16, 64, True), ("fire3", 16, 64, False), ("fire4", 32, 128, False),
             ("fire5", 32, 128, True), ("fire6", 48, 192, False), ("fire7", 48, 192, False),
             ("fire8", 64, 256, False), ("fire9", 64, 256, True),
             ("fire10", 64, 256, False), ("fire11", 64, 256, False)]
# SqueezeDet+'s squeeze widths (its fire10/fire11 keep 256+256 expands).
_V2_WIDE_SQUEEZE = {"fire2": 96, "fire3": 96, "fire4": 192, "fire5": 192, "fire6": 288,
                    "fire7": 288, "fire8": 384, "fire9": 384, "fire10": 384, "fire11": 384}


def squeezenet_stages(version: int, weights: str | None, batch_norm: bool,
                      wide: bool) -> list[Stage]:
    """conv1, fire2 … fire11 of SqueezeNet V1 (1.1 layout) or V2 (1.0 layout) as stages."""
    arch = "squeezenet1_1" if version == 1 else "squeezenet1_0"
    if wide and weights not in (None, "none"):
        raise RoadsightError("the wide SqueezeNet V2 has no ImageNet weights (its squeeze "
                             "layers differ); train it with --weights none")
    c1, k1 = (64, 3) if version == 1 else (96, 7)
    # "same" padding (as SqueezeDet's TensorFlow layers) gives its exact 78×24 grid at
    # 1248×384; torchvision's unpadded conv1 would give 77×23. Weights are unaffected.
    conv1: list[nn.Module] = [nn.Conv2d(3, c1, k1, stride=2, padding=k1 // 2)]
    if batch_norm:
        conv1.append(nn.BatchNorm2d(c1))
    conv1.append(nn.ReLU(inplace=True))
    stages = [Stage("conv1", nn.Sequential(*conv1), c1, 2)]
    inplanes, stride = c1, 2
    for name, squeeze, expand, pool_before in (_V1_FIRES if version == 1 else _V2_FIRES):
        if wide:
            squeeze = _V2_WIDE_SQUEEZE[name]
        layers: list[nn.Module] = []
        if pool_before:
            layers.append(nn.MaxPool2d(kernel_size=3, stride=2, ceil_mode=True))
            stride *= 2
        layers.append(Fire(inplanes, squeeze, expand, expand, batch_norm))
        stages.append(Stage(name, nn.Sequential(*layers), 2 * expand, stride))
        inplanes = 2 * expand
    _load_squeezenet(stages, pretrained_state(arch, weights), arch)
    return stages


def _load_squeezenet(stages: list[Stage], state: dict[str, Tensor] | None, arch: str) -> None:
    """Copy torchvision's conv1…fire9 convolutions into ours, in order."""
    if state is None:
        return
    theirs = [key[: -len(".weight")] for key in state
              if key.startswith("features.") and key.endswith(".weight")]
    ours = [m for s in stages if s.name not in ("fire10", "fire11")
            for m in s.module.modules() if isinstance(m, nn.Conv2d)]
    if len(theirs) != len(ours):
        raise RoadsightError(f"weights do not fit {arch}: {len(theirs)} convolutions, "
                             f"expected {len(ours)}")
    with torch.no_grad():
        for prefix, conv in zip(theirs, ours, strict=True):
            weight, bias = state[prefix + ".weight"], state[prefix + ".bias"]
            if weight.shape != conv.weight.shape:
                raise RoadsightError(f"weights do not fit {arch}: {prefix} has shape "
                                     f"{tuple(weight.shape)}, expected {tuple(conv.weight.shape)}")
            conv.weight.copy_(weight)
            conv.bias.copy_(bias)


# MobileNet V1 (Howard et al. 2017): (output channels, stride) of the 13 depthwise blocks.
_MOBILENET_V1 = [(64, 1), (128, 2), (128, 1), (256, 2), (256, 1), (512, 2), (512, 1),
                 (512, 1), (512, 1), (512, 1), (512, 1), (1024, 2), (1024, 1)]


def mobilenet_v1_stages(weights: str | None) -> list[Stage]:
    """conv0 … conv13 of MobileNet V1, built from torchvision's ``Conv2dNormActivation``.

    torchvision publishes no MobileNet V1 weights, so "imagenet" fails; ``weights`` may be a
    state dict of this trunk (keys ``conv0.0.weight`` …, as ``nn.Sequential`` of the stages).
    """
    if weights == "imagenet":
        raise RoadsightError("torchvision has no ImageNet weights for MobileNet V1; pass "
                             "--weights PATH (a state dict of roadsight's mobilenet_v1 trunk) "
                             "or --weights none")
    blocks = [("conv0", Conv2dNormActivation(3, 32, 3, stride=2), 32, 2)]
    cin, stride = 32, 2
    for i, (cout, s) in enumerate(_MOBILENET_V1, start=1):
        stride *= s
        block = nn.Sequential(Conv2dNormActivation(cin, cin, 3, stride=s, groups=cin),
                              Conv2dNormActivation(cin, cout, 1))
        blocks.append((f"conv{i}", block, cout, stride))
        cin = cout
    if weights not in (None, "none"):
        trunk = nn.Sequential()
        for name, module, _, _ in blocks:
            trunk.add_module(name, module)
        try:
            trunk.load_state_dict(state_dict_file(weights))
        except RuntimeError as problem:
            raise RoadsightError(f"{weights}: does not fit mobilenet_v1: "
                                 f"{str(problem).splitlines()[0]}") from None
    return [Stage(name, module, c, s) for name, module, c, s in blocks]
