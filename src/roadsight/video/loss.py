"""Training targets for refined slots: match each candidate to ground truth as in detection.

A slot whose candidate box overlaps a ground-truth box by IoU >= ``positive_iou`` is that
object (its class, and the box deltas that reach it, eq. 3.5); IoU < ``negative_iou`` with
every ground truth — and not mostly inside an ignore region (DontCare, other classes) — is
background; slots in between are ignored, as anchors are in the detector's matcher. Scores are
trained per class with binary cross-entropy (the refined score is a per-class sigmoid on top
of the detector's probability), boxes with smooth-L1 on the positives' deltas.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor
from torchvision.ops import box_iou

from roadsight.video.slots import SlotOutput, encode_boxes


@dataclass
class SlotLoss:
    """Weights and thresholds of the slot loss (defaults follow the detector's matcher)."""

    positive_iou: float = 0.5
    negative_iou: float = 0.4
    ignore_overlap: float = 0.5
    box_weight: float = 1.0

    def targets(self, candidates: Tensor, target: dict[str, Tensor], num_classes: int,
                ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """For one image's (K, 4) candidates: class targets (K, C), score weight (K,),
        positive mask (K,) and the matched ground-truth boxes (K, 4)."""
        k = candidates.shape[0]
        classes = candidates.new_zeros(k, num_classes)
        weight = candidates.new_ones(k)
        matched = candidates.clone()
        positive = torch.zeros(k, dtype=torch.bool, device=candidates.device)
        boxes = target["boxes"]
        if len(boxes):
            iou = box_iou(candidates, boxes)
            best, which = iou.max(dim=1)
            positive = best >= self.positive_iou
            between = (best >= self.negative_iou) & ~positive
            weight[between] = 0.0
            labels = target["labels"][which[positive]] - 1
            classes[positive.nonzero().squeeze(1), labels] = 1.0
            matched = boxes[which]
        ignore = target.get("ignore")
        if ignore is not None and len(ignore):
            inter = _intersection(candidates, ignore)
            area = (candidates[:, 2:] - candidates[:, :2]).clamp(min=1e-6).prod(dim=1)
            inside = (inter / area[:, None]).max(dim=1).values >= self.ignore_overlap
            weight[inside & ~positive] = 0.0
        return classes, weight, positive, matched

    def __call__(self, candidates: Tensor, output: SlotOutput,
                 targets: list[dict[str, Tensor]]) -> dict[str, Tensor]:
        """Mean over the batch of one frame: ``{"loss", "loss_score", "loss_box"}``."""
        num_classes = output.logits.shape[-1]
        score_terms, box_terms = [], []
        for b, target in enumerate(targets):
            classes, weight, positive, matched = self.targets(candidates[b].detach(), target,
                                                              num_classes)
            bce = F.binary_cross_entropy_with_logits(output.logits[b], classes,
                                                     reduction="none").sum(dim=1)
            score_terms.append((bce * weight).sum() / weight.sum().clamp(min=1.0))
            if positive.any():
                goal = encode_boxes(matched[positive], candidates[b][positive].detach())
                box_terms.append(F.smooth_l1_loss(output.deltas[b][positive], goal,
                                                  reduction="sum") / positive.sum())
            else:
                box_terms.append(output.deltas[b].sum() * 0.0)
        loss_score = torch.stack(score_terms).mean()
        loss_box = torch.stack(box_terms).mean()
        return {"loss": loss_score + self.box_weight * loss_box, "loss_score": loss_score,
                "loss_box": loss_box}


def _intersection(a: Tensor, b: Tensor) -> Tensor:
    lt = torch.maximum(a[:, None, :2], b[None, :, :2])
    rb = torch.minimum(a[:, None, 2:], b[None, :, 2:])
    return (rb - lt).clamp(min=0).prod(dim=2)
