"""Copy-paste: real object crops pasted into synthetic and real training frames.

With a handful of labelled real frames, the real objects are the scarce thing: pasting their
crops into other frames (synthetic ones included) shows the detector real cars, people and
cyclists on many backgrounds, in many places, at many sizes. The mask is estimated from the
box: the crop is the box plus a margin, opaque inside the box and fading to transparent over
the margin, so the object's own outline and a little of its context come along.

The labels stay KITTI-consistent. A pasted object is placed on the road plane (its image height
proportional to the distance of its bottom edge below the horizon, as for a camera at KITTI's
height) and only in front of every labelled object it overlaps (its bottom edge lower in the
image), never over a DontCare/ignore region; its box is exactly where its box pixels landed.
An object it covers gets occlusion level 1 (partly) or 2 (largely) by the share of its box
covered, and one covered almost entirely becomes an ignore region (no positive, no negative).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor
from torchvision.transforms.v2 import functional as TF

from roadsight.datasets.transforms import CopyPaste, DetectionSample

HORIZON = 172.854 / 375  # KITTI's principal row as a share of the image height
PARTLY, LARGELY, HIDDEN = 0.05, 0.4, 0.8  # covered shares for occlusion 1, 2 and ignore
PLACEMENT_TRIES = 8


@dataclass(frozen=True)
class Crop:
    """One object cut out of a frame: pixels, alpha, where its box lies in the crop."""

    image: Tensor  # (3, h, w) float in [0, 1]
    alpha: Tensor  # (h, w) float in [0, 1]
    box: tuple[float, float, float, float]  # the object's box in crop pixels
    label: int  # 1-based class index
    truncated: float
    bottom: float  # the box's bottom below the horizon, as a share of the source height
    source_height: int  # height of the frame it came from, pixels


def _feathered_alpha(h: int, w: int, box: tuple[float, float, float, float]) -> Tensor:
    """1 inside ``box``, falling linearly to 0 at the crop's edges (the margin)."""
    x1, y1, x2, y2 = box
    xs, ys = torch.arange(w, dtype=torch.float32), torch.arange(h, dtype=torch.float32)
    ax = torch.minimum((xs + 1) / max(x1 + 1, 1), (w - xs) / max(w - x2, 1)).clamp(0, 1)
    ay = torch.minimum((ys + 1) / max(y1 + 1, 1), (h - ys) / max(h - y2, 1)).clamp(0, 1)
    return torch.minimum(ay[:, None], ax[None, :])


def crop_bank(frames: Sequence, config: CopyPaste) -> list[Crop]:
    """Clean objects of ``frames`` (``DetectionFrames``), each cut with its margin."""
    crops = []
    for source in frames:
        for i in range(len(source)):
            labels = source.labels(i)
            rgb = None
            for k, name in enumerate(labels.type):
                if name not in source.classes:
                    continue
                x1, y1, x2, y2 = (float(v) for v in labels.bbox[k])
                if (y2 - y1 < config.min_height or labels.occluded[k] > config.max_occluded
                        or labels.truncated[k] > config.max_truncated):
                    continue
                if rgb is None:
                    rgb = source.image(i)
                H, W = rgb.shape[:2]
                if y2 / H <= HORIZON + 0.02:  # bottom at the horizon: no distance to scale
                    continue
                mx, my = config.margin * (x2 - x1), config.margin * (y2 - y1)
                cx1, cy1 = max(0, int(x1 - mx)), max(0, int(y1 - my))
                cx2, cy2 = min(W, int(np.ceil(x2 + mx)) + 1), min(H, int(np.ceil(y2 + my)) + 1)
                image = torch.from_numpy(np.array(rgb[cy1:cy2, cx1:cx2])).permute(2, 0, 1)
                box = (x1 - cx1, y1 - cy1, x2 - cx1, y2 - cy1)
                crops.append(Crop(image=image.float() / 255,
                                  alpha=_feathered_alpha(cy2 - cy1, cx2 - cx1, box), box=box,
                                  label=source.classes.index(name) + 1,
                                  truncated=float(labels.truncated[k]),
                                  bottom=y2 / H - HORIZON, source_height=H))
    return crops


def _covered(boxes: Tensor, box: Tensor) -> Tensor:
    """Share of each of ``boxes`` (N, 4) covered by ``box`` (4,)."""
    lt = torch.maximum(boxes[:, :2], box[:2])
    rb = torch.minimum(boxes[:, 2:], box[2:])
    inter = (rb - lt).clamp(min=0).prod(dim=1)
    return inter / (boxes[:, 2:] - boxes[:, :2]).prod(dim=1).clamp(min=1e-6)


def paste_one(sample: DetectionSample, crop: Crop, scale: float, x: float, flip: bool
              ) -> DetectionSample | None:
    """``crop`` pasted at ``scale`` times its distance below the horizon, its box's left edge
    at ``x`` (a share of the free width); None where the rules above forbid the placement."""
    H, W = sample.image.shape[-2:]
    zoom = scale * H / crop.source_height  # crop pixels -> frame pixels
    h, w = crop.image.shape[-2:]
    new_h, new_w = max(1, round(h * zoom)), max(1, round(w * zoom))
    if new_w >= W or new_h >= H or new_h < 4:
        return None
    bx1, by1, bx2, by2 = (v * (new_w / w if i % 2 == 0 else new_h / h)
                          for i, v in enumerate(crop.box))
    if flip:
        bx1, bx2 = new_w - bx2, new_w - bx1
    # Top-left of the resized crop: the box bottom on the road row of its new distance.
    top = round(H * (HORIZON + crop.bottom * scale) - by2)
    left = round(x * (W - new_w))
    if top < 0 or top + new_h > H:
        return None
    box = torch.tensor([left + bx1, top + by1, left + bx2, top + by2], dtype=torch.float32)
    if len(sample.ignore) and (_covered(sample.ignore, box) > 0).any():
        return None
    covered = _covered(sample.boxes, box) if len(sample.boxes) else torch.zeros(0)
    overlapping = covered > 0
    if (sample.boxes[overlapping, 3] > box[3]).any():  # it would stand behind one of them
        return None
    image = TF.resize(crop.image, [new_h, new_w], antialias=True)
    alpha = TF.resize(crop.alpha[None], [new_h, new_w], antialias=True)[0].clamp(0, 1)
    if flip:
        image, alpha = image.flip(-1), alpha.flip(-1)
    canvas = sample.image.clone()
    window = canvas[:, top:top + new_h, left:left + new_w]
    canvas[:, top:top + new_h, left:left + new_w] = alpha * image + (1 - alpha) * window
    hidden = covered >= HIDDEN
    occluded = sample.occluded.clone()
    occluded[covered >= PARTLY] = torch.clamp(occluded[covered >= PARTLY], min=1)
    occluded[covered >= LARGELY] = torch.clamp(occluded[covered >= LARGELY], min=2)
    keep = ~hidden
    return DetectionSample(
        image=canvas,
        boxes=torch.cat([sample.boxes[keep], box[None]]),
        labels=torch.cat([sample.labels[keep], torch.tensor([crop.label])]),
        truncated=torch.cat([sample.truncated[keep], torch.tensor([crop.truncated])]),
        occluded=torch.cat([occluded[keep], torch.tensor([0])]),
        ignore=torch.cat([sample.ignore, sample.boxes[hidden]]))


def paste_objects(sample: DetectionSample, bank: Sequence[Crop], rng: np.random.Generator,
                  config: CopyPaste) -> DetectionSample:
    """With probability ``config.prob``, paste 1..``max_objects`` crops of ``bank``."""
    if not bank or rng.random() >= config.prob:
        return sample
    for _ in range(int(rng.integers(1, config.max_objects + 1))):
        crop = bank[int(rng.integers(len(bank)))]
        for _ in range(PLACEMENT_TRIES):
            pasted = paste_one(sample, crop, float(rng.uniform(*config.scale)),
                               float(rng.random()), bool(rng.random() < 0.5))
            if pasted is not None:
                sample = pasted
                break
    return sample
