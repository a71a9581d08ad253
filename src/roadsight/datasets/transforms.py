"""Box-aware augmentation for detection frames, driven by an explicit numpy generator.

Why an explicit generator and not ``transforms.v2``'s random classes: those draw from torch's
global RNG, while core.trainer's exact resume needs the augmentation of step ``s`` to be a
pure function of ``(seed, s)``. So parameters are drawn here from ``rng`` and applied with
``torchvision.transforms.v2.functional``; the boxes follow the same affine map by hand.

A frame's per-box KITTI metadata (truncation, occlusion) stays aligned with its boxes: a box
cut by the crop has its truncation raised to the share that left the image, and a box mostly
cut away becomes an ignore region (no positive, no negative) instead of silently vanishing.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import torch
from torch import Tensor
from torchvision.transforms.v2 import functional as TF


@dataclass
class CopyPaste:
    """Pasting real object crops into training frames (``datasets.copy_paste``); off at 0.

    Crops are the train frames' own clean objects (at least ``min_height`` source pixels tall,
    occlusion at most ``max_occluded``, truncation at most ``max_truncated``) cut with a
    feathered ``margin`` (share of the box size) around the box: the mask is estimated from
    the box. Each pasted frame gets 1..``max_objects`` of them, placed on the road plane
    (height proportional to the bottom edge's distance below the horizon) at ``scale`` of
    their own distance.
    """

    prob: float = 0.0
    max_objects: int = 3
    margin: float = 0.08
    min_height: float = 25.0
    max_occluded: int = 0
    max_truncated: float = 0.15
    scale: list[float] = field(default_factory=lambda: [0.7, 1.4])


@dataclass
class AugmentConfig:
    """Augmentation strengths; ``flip=False``, ``scale=[1, 1]`` and zeros give a plain resize.

    ``crop``: when the scale draws above 1, the offset is drawn so the frame still covers the
    whole input: a random crop with KITTI's aspect, not a zoom with grey borders. ``hue``: the
    hue jitter (share of a turn). Both are off by default, which keeps older presets' random
    draws, and so their batches, exactly as they were.
    """

    flip: bool = True
    scale: list[float] = field(default_factory=lambda: [0.9, 1.15])
    translate: float = 0.08  # max shift, as a share of the input size
    brightness: float = 0.25
    contrast: float = 0.25
    saturation: float = 0.25
    hue: float = 0.0
    crop: bool = False
    min_visible: float = 0.5  # a box keeping less of its area than this becomes ignored
    copy_paste: CopyPaste = field(default_factory=CopyPaste)


@dataclass(frozen=True)
class DetectionSample:
    """One frame at network resolution: image ``(3, H, W)`` float in [0, 1] and its boxes."""

    image: Tensor
    boxes: Tensor  # (G, 4) float32 x1 y1 x2 y2
    labels: Tensor  # (G,) int64, 1-based class index
    truncated: Tensor  # (G,) float32
    occluded: Tensor  # (G,) int64
    ignore: Tensor  # (M, 4) float32 DontCare / ignored regions


def resize_and_place(sample: DetectionSample, out_size: tuple[int, int], scale: float = 1.0,
                     offset: tuple[float, float] = (0.0, 0.0), min_visible: float = 0.5
                     ) -> DetectionSample:
    """Resize the frame to ``scale × out_size`` and place it on an ``out_size`` canvas.

    ``offset`` (dx, dy) is where the resized frame's top-left corner lands (pixels; negative
    crops). Uncovered canvas is mid-grey, which the normalisation maps close to zero.
    """
    out_h, out_w = out_size
    src_h, src_w = sample.image.shape[-2:]
    new_h, new_w = max(1, round(out_h * scale)), max(1, round(out_w * scale))
    image = TF.resize(sample.image, [new_h, new_w], antialias=True)
    dx, dy = round(offset[0]), round(offset[1])
    canvas = torch.full((3, out_h, out_w), 0.5, dtype=image.dtype)
    x0, y0 = max(dx, 0), max(dy, 0)
    x1, y1 = min(dx + new_w, out_w), min(dy + new_h, out_h)
    if x1 > x0 and y1 > y0:
        canvas[:, y0:y1, x0:x1] = image[:, y0 - dy:y1 - dy, x0 - dx:x1 - dx]
    factor = torch.tensor([new_w / src_w, new_h / src_h] * 2)
    shift = torch.tensor([dx, dy] * 2, dtype=torch.float32)
    limits = torch.tensor([out_w, out_h] * 2, dtype=torch.float32)

    def move(boxes: Tensor) -> tuple[Tensor, Tensor]:
        moved = boxes * factor + shift
        clipped = torch.minimum(moved.clamp(min=0), limits)
        area = (moved[:, 2:] - moved[:, :2]).prod(dim=1).clamp(min=1e-6)
        kept = (clipped[:, 2:] - clipped[:, :2]).clamp(min=0).prod(dim=1)
        return clipped, kept / area

    boxes, visible = move(sample.boxes)
    ignore, ignore_visible = move(sample.ignore)
    keep = visible >= min_visible
    lost = boxes[~keep & (visible > 0)]
    return DetectionSample(
        image=canvas,
        boxes=boxes[keep],
        labels=sample.labels[keep],
        truncated=1 - (1 - sample.truncated[keep]) * visible[keep],
        occluded=sample.occluded[keep],
        ignore=torch.cat([ignore[ignore_visible > 0], lost]),
    )


def horizontal_flip(sample: DetectionSample) -> DetectionSample:
    """Mirror the frame and its boxes (x -> W - x)."""
    width = sample.image.shape[-1]

    def mirror(b: Tensor) -> Tensor:
        return torch.stack([width - b[:, 2], b[:, 1], width - b[:, 0], b[:, 3]], dim=1)

    return replace(sample, image=TF.horizontal_flip(sample.image), boxes=mirror(sample.boxes),
                   ignore=mirror(sample.ignore))


def photometric(sample: DetectionSample, rng: np.random.Generator,
                config: AugmentConfig) -> DetectionSample:
    """Brightness, contrast and saturation jitter; boxes are unchanged."""
    image = sample.image
    for strength, adjust in ((config.brightness, TF.adjust_brightness),
                             (config.contrast, TF.adjust_contrast),
                             (config.saturation, TF.adjust_saturation)):
        if strength > 0:
            image = adjust(image, float(rng.uniform(1 - strength, 1 + strength)))
    if config.hue > 0:
        image = TF.adjust_hue(image.clamp(0, 1), float(rng.uniform(-config.hue, config.hue)))
    return replace(sample, image=image.clamp(0, 1))


def augment(sample: DetectionSample, out_size: tuple[int, int], rng: np.random.Generator | None,
            config: AugmentConfig | None) -> DetectionSample:
    """Scale/translate jitter (or a random crop), flip and photometric jitter (or just the
    resize without rng)."""
    if rng is None or config is None:
        return resize_and_place(sample, out_size, min_visible=0.0)
    scale = float(rng.uniform(*config.scale))
    out_h, out_w = out_size
    # Centre the scaled frame, then shift it by up to ``translate`` of the input size.
    if config.crop and scale > 1:
        # Any window of the scaled frame, so the input stays covered (offsets are <= 0).
        dx = rng.uniform(0, 1) * (out_w - out_w * scale)
        dy = rng.uniform(0, 1) * (out_h - out_h * scale)
    else:
        dx = (out_w - out_w * scale) / 2 + rng.uniform(-1, 1) * config.translate * out_w
        dy = (out_h - out_h * scale) / 2 + rng.uniform(-1, 1) * config.translate * out_h
    sample = resize_and_place(sample, out_size, scale, (dx, dy), config.min_visible)
    if config.flip and rng.random() < 0.5:
        sample = horizontal_flip(sample)
    return photometric(sample, rng, config)
