"""What the frozen still-image detector hands the temporal model for one frame.

Per image: its top-K *pre-NMS* candidates (box, class probabilities, which anchor) and the
feature map of one tap. Candidates are taken before NMS on purpose: NMS is a hard, lossy
decision the LSTM should be able to revise (an occluded car whose score dipped this frame is
exactly what temporal context can bring back).

``extract_candidates`` drives the detector's own parts (resize + normalisation,
``Detector.maps`` — backbone, neck, head — then anchors, eq. 3.1 decoding, class scores): the
same computation as ``Detector.raw`` followed by ``decode``/``class_scores``, but keeping the
feature maps, which the detector's public forward does not return.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
import torch.nn.functional as F
from torch import Tensor

from roadsight.detect.postprocess import class_scores


@dataclass(frozen=True)
class FrameCandidates:
    """One frame of a batch, at the detector's input resolution.

    ``boxes`` (B, K, 4) x1 y1 x2 y2 input pixels; ``scores`` (B, K, C) class probabilities
    (background excluded); ``features`` (B, Cf, h, w) the chosen tap; ``stride`` its stride
    in input pixels; ``image_size`` (H, W) of the input.
    """

    boxes: Tensor
    scores: Tensor
    features: Tensor
    stride: int
    image_size: tuple[int, int]

    @property
    def num_slots(self) -> int:
        return int(self.boxes.shape[1])

    def to(self, device: str | torch.device) -> FrameCandidates:
        """The same candidates with their tensors on ``device``."""
        return replace(self, boxes=self.boxes.to(device),
                       scores=self.scores.to(device),
                       features=self.features.to(device))


def top_k_candidates(boxes: Tensor, scores: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """Keep the ``k`` anchors with the highest best-class score: (B, A, ·) -> (B, k, ·)."""
    k = min(k, boxes.shape[1])
    best = scores.max(dim=-1).values                       # (B, A)
    index = best.topk(k, dim=1).indices                    # (B, k)
    picked_boxes = torch.gather(boxes, 1, index[..., None].expand(-1, -1, 4))
    picked_scores = torch.gather(scores, 1, index[..., None].expand(-1, -1, scores.shape[-1]))
    return picked_boxes, picked_scores


@torch.no_grad()
def extract_candidates(detector, images: Tensor, k: int, tap: str | None = None,
                       ) -> FrameCandidates:
    """Run the frozen ``detector`` on ``images`` (B, 3, H, W) in [0, 1].

    ``tap``: which backbone output to hand over as the visual feature (default: the deepest
    requested tap, the one the document's "visual feature vector" comes from).
    """
    size = tuple(detector.input_size)
    if tuple(images.shape[-2:]) != size:
        images = F.interpolate(images, size=size, mode="bilinear", align_corners=False)
    x = (images - detector.mean) / detector.std
    features, deltas, logits, sizes = detector.maps(x)
    anchors = detector.anchors(sizes, size)
    boxes = detector.decode(deltas, anchors)
    scores = class_scores(logits, detector.loss.background)
    boxes, scores = top_k_candidates(boxes, scores, k)
    height, width = size
    limits = boxes.new_tensor([width, height, width, height])
    boxes = torch.minimum(boxes.clamp(min=0), limits)
    name = tap or detector.backbone.deepest_tap
    return FrameCandidates(boxes=boxes, scores=scores, features=features[name],
                           stride=int(detector.backbone.strides[name]), image_size=size)
