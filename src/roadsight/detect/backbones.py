"""Backbones with named feature taps (timm's ``features_only`` idea, torchvision's networks).

``build_backbone(name, taps, weights, batch_norm, wide)`` returns a :class:`Backbone` whose
forward gives an ordered dict ``{tap: feature map}`` and which knows each tap's channel count
and stride. Layers after the deepest requested tap are dropped, so a detector never pays for
a classifier tail it does not use.

Each tap also knows where its cells look: ``offsets[tap]`` is the input-pixel centre of the
receptive field of cell 0 (cell j's is ``offsets + j * strides``), from the convolution and
pooling arithmetic of the layers before it. Anchors are placed there (``detect.anchors``).

Tap names follow the field: VGG's ``conv4_3``/``conv5_3``/``conv6`` (SSD), ResNet's
``layer1..layer4``, SqueezeNet's ``fire2..fire11``, MobileNet V1's ``conv0..conv13``, and
``c3/c4/c5`` (strides 8/16/32, the FPN convention) for the torchvision MobileNets.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

import torch
import torchvision
from torch import Tensor, nn

from roadsight.core.errors import ConfigError, RoadsightError


@dataclass(frozen=True)
class Stage:
    """One run of layers that ends at a tap point: its output is the feature map ``name``."""

    name: str
    module: nn.Module
    channels: int
    stride: int


class Backbone(nn.Module):
    """Runs ``stages`` in order and returns the requested taps.

    Input: float ``B×3×H×W``, already normalized. Output: ``OrderedDict`` tap -> ``B×C×h×w``
    in the order of ``taps``. ``channels[tap]`` and ``strides[tap]`` describe each output.
    """

    def __init__(self, name: str, stages: list[Stage], taps: list[str]) -> None:
        super().__init__()
        known = [stage.name for stage in stages]
        unknown = [tap for tap in taps if tap not in known]
        if unknown or not taps:
            raise ConfigError(f"backbone {name!r}: unknown taps {unknown or taps}; "
                              f"available: {', '.join(known)}")
        deepest = max(known.index(tap) for tap in taps)
        kept = stages[: deepest + 1]
        self.name = name
        self.taps = list(taps)
        self.stages = nn.ModuleDict((stage.name, stage.module) for stage in kept)
        self.channels = {stage.name: stage.channels for stage in kept if stage.name in taps}
        self.strides = {stage.name: stage.stride for stage in kept if stage.name in taps}
        geometry = receptive_geometry([stage.module for stage in kept])
        for stage, (stride, _) in zip(kept, geometry, strict=True):
            if stride != stage.stride:
                raise ValueError(f"backbone {name!r}: layers of {stage.name} give stride "
                                 f"{stride}, declared {stage.stride}")
        self.offsets = {stage.name: offset for stage, (_, offset) in zip(kept, geometry,
                                                                          strict=True)
                        if stage.name in taps}
        # The tap the most layers feed (whatever the order the taps were listed in): the
        # document's "visual feature" for the temporal models.
        self.deepest_tap = kept[deepest].name

    def forward(self, x: Tensor) -> OrderedDict[str, Tensor]:
        found: dict[str, Tensor] = {}
        for name, stage in self.stages.items():
            x = stage(x)
            if name in self.channels:
                found[name] = x
        return OrderedDict((tap, found[tap]) for tap in self.taps)


def _pair(value: int | tuple[int, ...]) -> int:
    """Horizontal component of a conv/pool size (our grids are square in their arithmetic)."""
    return value if isinstance(value, int) else value[-1]


def receptive_geometry(stages: list[nn.Module]) -> list[tuple[int, float]]:
    """``(stride, centre of cell 0)`` in input pixels after each stage, from layer arithmetic.

    A layer with kernel k, stride s, padding p, dilation d puts its output cell i over input
    cells ``s·i - p + d·(k-1)/2``; composing these from pixel 0's centre (0.5: pixel 0 spans
    [0, 1]) gives each map's cell-0 centre. ResNet's ``downsample`` branch repeats its block's
    geometry in parallel, so it is skipped; every other parallel branch (fire expands,
    residual identities) keeps the centre and has stride 1.
    """
    stride, offset = 1, 0.5
    out = []
    for stage in stages:
        for name, layer in stage.named_modules():
            if "downsample" in name.split("."):
                continue
            if isinstance(layer, nn.Conv2d | nn.MaxPool2d):
                k, s = _pair(layer.kernel_size), _pair(layer.stride)
                p, d = _pair(layer.padding), _pair(layer.dilation)
                offset += stride * (d * (k - 1) / 2 - p)
                stride *= s
        out.append((stride, offset))
    return out


def torchvision_state_dict(arch: str) -> dict[str, Tensor]:
    """ImageNet weights of torchvision's ``arch`` via its weights API (cache, else download).

    Offline, the download fails: we say which file to put where, or to pass ``--weights PATH``.
    """
    weights = torchvision.models.get_model_weights(arch).DEFAULT
    filename = Path(urlparse(weights.url).path).name
    cache = Path(torch.hub.get_dir()) / "checkpoints"
    try:
        return weights.get_state_dict(progress=False)
    except (OSError, RuntimeError, ValueError) as problem:
        raise RoadsightError(
            f"ImageNet weights for {arch} are not cached and could not be downloaded "
            f"({type(problem).__name__}); put {filename} (from {weights.url}) into {cache}, "
            f"or pass --weights PATH (a state dict of torchvision's {arch})") from None


def state_dict_file(path: str | Path) -> dict[str, Tensor]:
    """A state dict saved with ``torch.save`` (a plain dict of tensors)."""
    from roadsight.core.foreign import read_state_dict

    return read_state_dict(path, "a backbone state dict (a plain dict of tensors)")


def pretrained_state(arch: str, weights: str | None) -> dict[str, Tensor] | None:
    """Resolve ``weights`` (None, "imagenet" or a file path) to a torchvision-layout state."""
    if weights is None or weights == "none":
        return None
    if weights == "imagenet":
        return torchvision_state_dict(arch)
    return state_dict_file(weights)


def load_into(model: nn.Module, state: dict[str, Tensor] | None, source: str) -> None:
    """Load a full torchvision state dict; a mismatch is the user's file, so explain it."""
    if state is None:
        return
    try:
        model.load_state_dict(state)
    except RuntimeError as problem:
        first = str(problem).splitlines()[0]
        raise RoadsightError(f"weights do not fit {source}: {first}") from None


def _vgg16(taps: list[str], weights: str | None, batch_norm: bool) -> Backbone:
    net = torchvision.models.vgg16()
    state = pretrained_state("vgg16", weights)
    load_into(net, state, "vgg16")
    f = net.features
    # SSD: pool5 becomes 3×3 stride 1 and fc6 a dilated 3×3 conv, so conv6 keeps stride 16.
    conv6 = nn.Conv2d(512, 1024, kernel_size=3, padding=6, dilation=6)
    if state is not None:
        with torch.no_grad():
            # SSD's subsampling of fc6 (4096×512×7×7): every 4th filter, every 3rd tap.
            fc6 = net.classifier[0]
            conv6.weight.copy_(fc6.weight.view(4096, 512, 7, 7)[::4, :, ::3, ::3])
            conv6.bias.copy_(fc6.bias[::4])
    stages = [
        Stage("conv4_3", f[:23], 512, 8),
        Stage("conv5_3", f[23:30], 512, 16),
        Stage("conv6", nn.Sequential(nn.MaxPool2d(3, 1, 1), conv6, nn.ReLU(inplace=True)),
              1024, 16),
    ]
    return Backbone("vgg16", stages, taps)


def _resnet(arch: str) -> Callable[[list[str], str | None, bool], Backbone]:
    def build(taps: list[str], weights: str | None, batch_norm: bool) -> Backbone:
        net = getattr(torchvision.models, arch)()
        load_into(net, pretrained_state(arch, weights), arch)
        stem = nn.Sequential(net.conv1, net.bn1, net.relu, net.maxpool, net.layer1)
        stages = [Stage("layer1", stem, 256, 4), Stage("layer2", net.layer2, 512, 8),
                  Stage("layer3", net.layer3, 1024, 16), Stage("layer4", net.layer4, 2048, 32)]
        return Backbone(arch, stages, taps)
    return build


def _torchvision_mobilenet(arch: str, cuts: tuple[int, int], channels: tuple[int, int, int]
                           ) -> Callable[[list[str], str | None, bool], Backbone]:
    def build(taps: list[str], weights: str | None, batch_norm: bool) -> Backbone:
        net = getattr(torchvision.models, arch)()
        load_into(net, pretrained_state(arch, weights), arch)
        f = net.features
        a, b = cuts
        stages = [Stage("c3", f[:a], channels[0], 8), Stage("c4", f[a:b], channels[1], 16),
                  Stage("c5", f[b:], channels[2], 32)]
        return Backbone(arch, stages, taps)
    return build


def _squeezenet(version: int) -> Callable[..., Backbone]:
    def build(taps: list[str], weights: str | None, batch_norm: bool,
              wide: bool = False) -> Backbone:
        from roadsight.detect.trunks import squeezenet_stages

        return Backbone(f"squeezenet_v{version}",
                        squeezenet_stages(version, weights, batch_norm, wide), taps)
    return build


def _mobilenet_v1(taps: list[str], weights: str | None, batch_norm: bool) -> Backbone:
    from roadsight.detect.trunks import mobilenet_v1_stages

    return Backbone("mobilenet_v1", mobilenet_v1_stages(weights), taps)


BACKBONES: dict[str, Callable[..., Backbone]] = {
    "vgg16": _vgg16,
    "resnet50": _resnet("resnet50"),
    "resnet101": _resnet("resnet101"),
    "squeezenet_v1": _squeezenet(1),
    "squeezenet_v2": _squeezenet(2),
    "mobilenet_v1": _mobilenet_v1,
    "mobilenet_v2": _torchvision_mobilenet("mobilenet_v2", (7, 14), (32, 96, 1280)),
    "mobilenet_v3_large": _torchvision_mobilenet("mobilenet_v3_large", (7, 13),
                                                 (40, 112, 960)),
}


def build_backbone(name: str, taps: list[str], weights: str | None = None,
                   batch_norm: bool = False, wide: bool = False) -> Backbone:
    """Build backbone ``name`` returning ``taps``.

    ``weights``: None (from scratch), "imagenet" (torchvision's weights API) or a path to a
    state dict. ``batch_norm`` adds BatchNorm to the SqueezeNet trunks (for training from
    scratch); ``wide`` selects SqueezeDet+'s wider squeeze layers for ``squeezenet_v2``.
    """
    if name not in BACKBONES:
        raise ConfigError(f"unknown backbone {name!r}; available: {', '.join(BACKBONES)}")
    squeeze = name.startswith("squeezenet")
    if batch_norm and not squeeze:
        raise ConfigError(f"batch_norm is an option of the SqueezeNet trunks, not of {name}")
    if wide and name != "squeezenet_v2":
        raise ConfigError("wide is an option of squeezenet_v2 (SqueezeDet+) only")
    if squeeze:
        return BACKBONES[name](taps, weights, batch_norm, wide)
    return BACKBONES[name](taps, weights, batch_norm)
