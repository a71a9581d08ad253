"""Anchor matching: which anchor learns which ground truth, which are background, which neither.

The document's rule (ch. 3): each ground truth takes its highest-IoU anchor, and every anchor
with IoU > ``positive_iou`` (0.7) is matched too. Anchors below ``negative_iou`` are background;
those in between are left out of the loss (SSD/Faster R-CNN practice, so near-misses are not
punished as background). DontCare regions and ignored ground truth (classes the model does not
learn, e.g. Van for a Car model — KITTI's evaluator ignores them too) never create negatives.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor
from torchvision.ops import box_area, box_iou

NEGATIVE = -1  # background: trained to predict "nothing"
IGNORED = -2  # out of the loss


def intersection_over_first(a: Tensor, b: Tensor) -> Tensor:
    """``(N, 4), (M, 4) -> (N, M)``: share of each ``a`` box covered by each ``b`` box."""
    lt = torch.max(a[:, None, :2], b[None, :, :2])
    rb = torch.min(a[:, None, 2:], b[None, :, 2:])
    inter = (rb - lt).clamp(min=0).prod(dim=2)
    return inter / box_area(a).clamp(min=1e-6)[:, None]


@dataclass
class Matcher:
    """Assigns anchors to ground truth; see the module docstring for the rules.

    Args:
        positive_iou: IoU above which an anchor is matched (besides each GT's best anchor).
        negative_iou: IoU below which an unmatched anchor is background.
        ignore_overlap: an anchor with more than this share of its area inside a DontCare /
            ignored region (or IoU ≥ ``negative_iou`` with it) is not background.
        best_k: each ground truth also takes its ``best_k`` highest-IoU anchors whose IoU is
            at least ``best_k_iou`` (1: only its best one, the document's rule). Why: a car
            clears ``positive_iou`` with 7.5 anchors on average, a thin pedestrian with 1.3,
            so the small classes get 20x fewer positive terms than cars.
    """

    positive_iou: float = 0.7
    negative_iou: float = 0.4
    ignore_overlap: float = 0.5
    best_k: int = 1
    best_k_iou: float = 0.3

    def __call__(self, anchors: Tensor, boxes: Tensor, ignore: Tensor | None = None) -> Tensor:
        """``anchors (A, 4), boxes (G, 4), ignore (M, 4) -> (A,)`` GT index, NEGATIVE or IGNORED."""
        matches = torch.full((anchors.shape[0],), NEGATIVE, dtype=torch.int64,
                             device=anchors.device)
        if boxes.numel():
            iou = box_iou(boxes, anchors)  # (G, A)
            best_iou, best_gt = iou.max(dim=0)
            matches[best_iou >= self.negative_iou] = IGNORED
            positive = best_iou > self.positive_iou
            matches[positive] = best_gt[positive]
            # Every ground truth gets its best anchor, however low the IoU (eq. 3.2's 1_ijk);
            # a degenerate (zero-area) box has no best anchor.
            real = torch.nonzero((boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1]))[:, 0]
            if self.best_k > 1 and len(real):
                top_iou, top = iou[real].topk(min(self.best_k, iou.shape[1]), dim=1)
                keep = top_iou >= self.best_k_iou
                matches[top[keep]] = real[:, None].expand_as(top)[keep]
            matches[iou[real].argmax(dim=1)] = real
        if ignore is not None and ignore.numel():
            covered = (intersection_over_first(anchors, ignore).max(dim=1).values
                       > self.ignore_overlap)
            near = box_iou(anchors, ignore).max(dim=1).values >= self.negative_iou
            matches[(matches == NEGATIVE) & (covered | near)] = IGNORED
        return matches
