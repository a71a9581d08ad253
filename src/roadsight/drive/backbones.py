"""Per-frame feature extractors for the steering models (chapter 5).

Every backbone takes float ``(B, 3, H, W)`` RGB in [0, 1] of any size, crops the sky and the
bonnet (fractions of the height: a documented choice, the document resizes whole frames),
resizes to its own input, normalizes, and returns ``(B, out_features)``.

- ``sim``: the document's simulator CNN (Fig. 5.10): 16x32 input (configurable); conv 8@3x3,
  ReLU, max-pool 2x2; the same again; dropout 0.2; FC 50. (Padding 1 keeps 4x8 maps before
  the FC: the figure does not say.)
- ``vgg16``: ImageNet VGG16 up to its first fully connected layer (4096-d after ReLU), frozen
  (section 5.3: "only the parameters in the LSTM layer are updated").
- ``pilotnet``: NVIDIA PilotNet (2016): 66x200 YUV; conv 24, 36, 48 (5x5, stride 2), 64, 64
  (3x3); FC 100, 50, 10: the well-known baseline. Its final FC 1 is the Base head.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from roadsight.core.errors import RoadsightError

BACKBONES = ("sim", "vgg16", "pilotnet")
YAW_FEATURES = 16  # outputs of the correlation layer's MLP
VGG16_FILE = "vgg16-397923af.pth"  # torchvision's IMAGENET1K_V1 file name in the torch cache


@dataclass
class BackboneConfig:
    """Which feature extractor, how frames are cropped, and where its weights come from."""

    name: str = "sim"
    crop_top: float = 0.35  # fraction of rows dropped at the top (sky, trees)
    crop_bottom: float = 0.15  # fraction dropped at the bottom (bonnet)
    dropout: float = 0.2  # simulator CNN only (Fig. 5.10)
    features: int = 50  # simulator CNN only: FC size (Fig. 5.10)
    input_size: tuple[int, int] = (16, 32)  # simulator CNN only: (H, W) after the crop
    weights: str | None = None  # vgg16: "imagenet", a state-dict PATH, or None (random)
    # Simulator CNN only: > 0 stacks each frame with the one ``motion`` steps earlier (6
    # channels). One frame shows no speed; CarRacing's expert throttles by speed, and a
    # single-frame model overspeeds into curves (see SteeringModel.features).
    motion: int = 0
    # (a, b): keep the ``crop_bottom`` rows instead of dropping them, blanked except columns
    # a..b and their mirror image 1-b..1-a (fractions of the width; the mirror keeps the
    # window of a flipped training frame). CarRacing draws its dashboard there: the
    # speedometer (a state a driver reads, and the only view of speed in one frame) next to
    # the steering indicator (the label itself, which must stay hidden).
    bar_window: tuple[float, float] | None = None
    # Simulator CNN with motion only: > 0 adds a 1-D horizontal correlation layer (FlowNet's
    # idea, one row band): the cost of shifting the earlier frame by -S..S pixels (of the
    # frame as given, e.g. 80 wide) onto the current one, over the rows ``correlation_band``
    # (fractions of the height: distant scenery, which moves sideways only when the car
    # turns). Its minimum is the yaw between the frames, i.e. the steering being applied:
    # on the lake log that shift correlates -0.89 with the previous label, and a 50-NN median
    # on two consecutive shifts (40x80 frames) scores 0.26x always-0's MAE on the last 20 %.
    correlation: int = 0
    correlation_band: tuple[float, float] = (0.25, 0.44)


class _Cropped(nn.Module):
    """Crop rows, resize to ``size`` with antialiasing."""

    def __init__(self, config: BackboneConfig, size: tuple[int, int]) -> None:
        super().__init__()
        if not 0 <= config.crop_top < 1 or not 0 <= config.crop_bottom < 1 \
                or config.crop_top + config.crop_bottom >= 1:
            raise RoadsightError(f"crop_top={config.crop_top} and crop_bottom="
                                 f"{config.crop_bottom} must be fractions leaving some rows")
        window = config.bar_window
        if window is not None and not 0 <= window[0] < window[1] <= 1:
            raise RoadsightError(f"bar_window={window} must be fractions 0 <= a < b <= 1")
        self.crop = (config.crop_top, config.crop_bottom)
        self.bar_window = None if window is None else tuple(window)
        self.size = size

    def crop_resize(self, x: torch.Tensor) -> torch.Tensor:
        h = x.shape[-2]
        top, bottom = round(h * self.crop[0]), h - round(h * self.crop[1])
        if self.bar_window is not None:
            w = x.shape[-1]
            a, b = round(w * self.bar_window[0]), round(w * self.bar_window[1])
            keep = torch.zeros(w, dtype=torch.bool, device=x.device)
            keep[a:b] = True
            keep |= keep.flip(0)
            x = x.clone()
            x[..., bottom:, ~keep] = 0.0
            bottom = h
        x = x[..., top:bottom, :]
        if tuple(x.shape[-2:]) != self.size:
            x = F.interpolate(x, size=self.size, mode="bilinear", align_corners=False,
                              antialias=True)
        return x


class SimulatorCNN(_Cropped):
    """Fig. 5.10. Input ``(B, 3, H, W)`` in [0, 1]; output ``(B, features)`` (linear FC 50)."""

    def __init__(self, config: BackboneConfig) -> None:
        h, w = config.input_size
        if h % 4 or w % 4:
            raise RoadsightError(f"input_size {config.input_size}: both sides must be "
                                 "multiples of 4 (two 2x2 poolings)")
        if config.motion < 0:
            raise RoadsightError(f"motion={config.motion}: frames back, 0 for a single frame")
        if config.correlation and not config.motion:
            raise RoadsightError("correlation compares a frame with an earlier one: set "
                                 "motion >= 1 too")
        band = config.correlation_band
        if config.correlation < 0 or not 0 <= band[0] < band[1] <= 1:
            raise RoadsightError(f"correlation={config.correlation} must be >= 0 and "
                                 f"correlation_band={band} fractions 0 <= a < b <= 1")
        super().__init__(config, (h, w))
        self.motion = config.motion
        self.correlation = config.correlation
        self.band = tuple(band)
        channels = 6 if config.motion else 3
        self.body = nn.Sequential(
            nn.Conv2d(channels, 8, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),  # (B, 8, 8, 16)
            nn.Conv2d(8, 8, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),  # (B, 8, 4, 8)
            nn.Dropout(config.dropout), nn.Flatten(),
            nn.Linear(8 * (h // 4) * (w // 4), config.features),
        )
        # Correlation features (2S+1 normalized costs, the soft-argmin shift split by sign)
        # through a small MLP: the steering is a dead-zone function of the shift (0 for small
        # drifts, a key press for large ones), which the Base head (ReLU, linear) alone cannot
        # form from a linear shift.
        self.out_features = config.features
        if config.correlation:
            self.yaw = nn.Sequential(nn.Linear(2 * config.correlation + 3, 32), nn.ReLU(),
                                     nn.Linear(32, YAW_FEATURES), nn.ReLU())
            self.out_features += YAW_FEATURES
            self.register_buffer("offsets", torch.arange(-config.correlation,
                                                         config.correlation + 1.0),
                                 persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        features = self.body(self.crop_resize(x) - 0.5)
        if not self.correlation:
            return features
        return torch.cat([features, self.yaw(self.shift_costs(x))], 1)

    def shift_costs(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 6, H, W)`` (current, earlier frame) -> ``(B, 2S+3)`` yaw features."""
        h, w, s = x.shape[-2], x.shape[-1], self.correlation
        if w <= 2 * s:
            raise RoadsightError(f"correlation={s}: frames {w} px wide are too narrow")
        a, b = round(h * self.band[0]), max(round(h * self.band[0]) + 1, round(h * self.band[1]))
        current, earlier = x[:, :3, a:b].mean(1), x[:, 3:6, a:b].mean(1)
        reference = earlier[..., s:w - s]
        # (B, rows, 2S+1, W-2S): window d+S is current[..., S+d : W-S+d], one strided view.
        windows = current.unfold(-1, w - 2 * s, 1)
        costs = (windows - reference[:, :, None]).abs().mean((-1, 1))
        costs = costs - costs.min(1, keepdim=True).values
        costs = costs / (costs.mean(1, keepdim=True) + 1e-6)
        shift = (torch.softmax(-4.0 * costs, 1) * self.offsets.to(x.dtype)).sum(1, keepdim=True)
        return torch.cat([costs, shift.clamp(min=0), (-shift).clamp(min=0)], 1)


class PilotNet(_Cropped):
    """NVIDIA PilotNet without its last FC; output the 10-d layer (after ELU)."""

    # BT.601 RGB -> YUV, the colour space PilotNet was trained in.
    _YUV = ((0.299, 0.587, 0.114), (-0.14713, -0.28886, 0.436), (0.615, -0.51499, -0.10001))

    def __init__(self, config: BackboneConfig) -> None:
        super().__init__(config, (66, 200))
        self.register_buffer("yuv", torch.tensor(self._YUV), persistent=False)
        act = nn.ELU
        self.body = nn.Sequential(
            nn.Conv2d(3, 24, 5, stride=2), act(), nn.Conv2d(24, 36, 5, stride=2), act(),
            nn.Conv2d(36, 48, 5, stride=2), act(), nn.Conv2d(48, 64, 3), act(),
            nn.Conv2d(64, 64, 3), act(), nn.Flatten(),  # (B, 64 * 1 * 18)
            nn.Linear(64 * 18, 100), act(), nn.Linear(100, 50), act(), nn.Linear(50, 10), act(),
        )
        self.out_features = 10

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.crop_resize(x)
        yuv = torch.einsum("ij,bjhw->bihw", self.yuv, x)
        return self.body(yuv * 2.0 - torch.tensor([1.0, 0.0, 0.0], device=x.device)[:, None, None])


class VGG16Fc1(_Cropped):
    """Frozen ImageNet VGG16 up to fc1 (4096-d, after ReLU), always in eval mode."""

    _MEAN = (0.485, 0.456, 0.406)
    _STD = (0.229, 0.224, 0.225)

    def __init__(self, config: BackboneConfig) -> None:
        super().__init__(config, (224, 224))
        from torchvision.models import vgg16

        state = vgg16_state_dict(config.weights) if config.weights is not None else None
        net = vgg16(weights=None)
        if state is not None:
            try:
                net.load_state_dict(state)
            except (RuntimeError, TypeError) as problem:
                raise RoadsightError(f"--weights {config.weights}: not a torchvision vgg16 "
                                     f"state dict ({str(problem).splitlines()[0]})") from None
        self.features = net.features
        self.avgpool = net.avgpool
        self.fc1 = net.classifier[0]
        self.register_buffer("mean", torch.tensor(self._MEAN)[:, None, None], persistent=False)
        self.register_buffer("std", torch.tensor(self._STD)[:, None, None], persistent=False)
        for p in self.parameters():
            p.requires_grad_(False)
        self.out_features = 4096

    def train(self, mode: bool = True) -> VGG16Fc1:
        # Frozen: batch statistics or dropout must never change with the head's mode.
        return super().train(False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (self.crop_resize(x) - self.mean) / self.std
        x = torch.flatten(self.avgpool(self.features(x)), 1)
        return F.relu(self.fc1(x))


def vgg16_state_dict(weights: str) -> dict[str, torch.Tensor]:
    """ImageNet VGG16 weights from torchvision's cache/download, or from a file."""
    if weights != "imagenet":
        from roadsight.core.foreign import read_state_dict

        return read_state_dict(weights, "a torchvision vgg16 state dict, e.g. " + VGG16_FILE)
    from torchvision.models import VGG16_Weights

    try:
        return VGG16_Weights.IMAGENET1K_V1.get_state_dict(progress=False)
    except Exception as problem:  # URLError, OSError, ...: offline
        cache = Path(torch.hub.get_dir()) / "checkpoints" / VGG16_FILE
        raise RoadsightError(f"ImageNet VGG16 weights are not available ({type(problem).__name__}"
                             f"): place {VGG16_FILE} at {cache} or pass --weights PATH") from None


def build_backbone(config: BackboneConfig) -> nn.Module:
    """The backbone named by ``config.name`` (one of ``BACKBONES``)."""
    if config.name == "sim":
        return SimulatorCNN(config)
    if config.motion:
        raise RoadsightError(f"motion (stacked frames) is a sim-backbone option, not "
                             f"{config.name}'s")
    if config.name == "pilotnet":
        return PilotNet(config)
    if config.name == "vgg16":
        return VGG16Fc1(config)
    raise RoadsightError(f"unknown backbone {config.name!r}; choose one of {', '.join(BACKBONES)}")
