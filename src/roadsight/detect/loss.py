"""Detection loss: eq. 3.2–3.6 plus the background term the document leaves out.

As written (eq. 3.2–3.6) the loss only sees matched anchors: class cross-entropy (eq. 3.3) and
smooth-L1 on the box offsets (eq. 3.4, targets eq. 3.5), both divided by the number of matched
anchors. Without a background term every anchor learns to fire, so we add one, as a choice:

- ``"ssd"`` (default): column 0 of the scores is a background class of the softmax; the
  background term is its cross-entropy over the hardest negatives, at most
  ``negatives_per_positive`` (3) per positive (SSD's hard-negative mining).
- ``"squeezedet"``: column 0 is an objectness logit; its sigmoid regresses to the IoU of the
  predicted box with its ground truth on positives (weight ``objectness_positive``, 75) and
  to 0 on negatives (weight ``objectness_negative``, 100, averaged over negatives).
- ``"focal"``: the same softmax as ``"ssd"``, but every positive and every negative anchor
  enters the cross-entropy, each scaled by ``(1 - p_true) ** focal_gamma`` (Lin et al.'s focal
  loss in its softmax form), so the easy negatives and the easy car anchors stop drowning the
  rare classes' hard anchors that mining at a fixed 3:1 ratio keeps. Written here because
  torchvision ships only the sigmoid form (``torchvision.ops.sigmoid_focal_loss``), whose
  scores would not be the softmax the post-processing and the exports read.

``iou_weight`` > 0 adds a term on the decoded boxes of the positives, the Distance-IoU loss
(Zheng et al., 2020; ``torchvision.ops.distance_box_iou_loss``): smooth-L1 on the offsets
weighs every coordinate alike, while KITTI scores a car by IoU >= 0.7, which a loss on IoU
itself aims at directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor
from torchvision.models.detection._utils import BoxCoder
from torchvision.ops import box_iou, distance_box_iou_loss

from roadsight.core.distributed import global_count
from roadsight.detect.matcher import NEGATIVE


@dataclass
class DetectionLoss:
    """Loss terms for one batch; each term is returned (and logged) separately."""

    background: Literal["ssd", "squeezedet", "focal"] = "ssd"
    negatives_per_positive: float = 3.0
    min_negatives: int = 16
    box_weight: float = 1.0
    objectness_positive: float = 75.0
    objectness_negative: float = 100.0
    focal_gamma: float = 2.0
    # Weight of each class's positive anchors in the class and box terms (None: all 1), in
    # model.classes order. Why: on the demo's frames cars hold 86-93% of the positive anchors
    # (416 training cars, 136 pedestrians, 37 cyclists, and a car matches more anchors).
    class_weights: list[float] | None = None
    iou_weight: float = 0.0

    def __call__(self, deltas: Tensor, logits: Tensor, anchors: Tensor, matches: Tensor,
                 targets: list[dict[str, Tensor]], coder: BoxCoder) -> dict[str, Tensor]:
        """``deltas (N, A, 4), logits (N, A, 1+C), anchors (A, 4), matches (N, A)``."""
        # In float32 whatever the autocast dtype: bfloat16 box targets round a 1000-px
        # coordinate to 4 px, which can collapse a thin box to zero width (log 0 = inf).
        deltas, logits = deltas.float(), logits.float()
        positive = matches >= 0
        # Under torchrun: the count of the global batch, per rank (core.distributed).
        n_matched = global_count(positive.sum()).clamp(min=1).to(deltas.dtype)
        gt_boxes = torch.zeros_like(deltas)
        labels = torch.zeros(matches.shape, dtype=torch.int64, device=deltas.device)
        for i, target in enumerate(targets):
            idx = matches[i][positive[i]]
            gt_boxes[i][positive[i]] = target["boxes"][idx].to(deltas.dtype)
            labels[i][positive[i]] = target["labels"][idx]
        anchors_pos = anchors.expand_as(deltas)[positive]
        box_targets = coder.encode_single(gt_boxes[positive], anchors_pos)  # eq. 3.5
        weight = self._weights(labels[positive])
        loss_box = (F.smooth_l1_loss(deltas[positive], box_targets, beta=1 / 9,
                                     reduction="none").sum(dim=1) * weight).sum() \
            / n_matched  # eq. 3.4
        if self.background == "ssd":
            terms = self._ssd(logits, labels, positive, matches == NEGATIVE, n_matched, weight)
        elif self.background == "focal":
            terms = self._focal(logits, labels, positive, matches == NEGATIVE, n_matched, weight)
        elif self.background == "squeezedet":
            with torch.no_grad():
                pred = coder.decode_single(deltas[positive].detach(), anchors_pos)
                iou = box_iou(pred, gt_boxes[positive]).diagonal() if len(pred) else pred[:, 0]
            terms = self._squeezedet(logits, labels, positive, matches == NEGATIVE, n_matched,
                                     iou, weight)
        else:
            raise ValueError(f"unknown background model {self.background!r}")
        terms["loss_box"] = loss_box
        if self.iou_weight > 0:
            pred = coder.decode_single(deltas[positive], anchors_pos)
            terms["loss_iou"] = self.iou_weight * (distance_box_iou_loss(
                pred, gt_boxes[positive]) * weight).sum() / n_matched
        terms["loss"] = sum(v for k, v in terms.items() if k != "loss_box") \
            + self.box_weight * loss_box  # eq. 3.2 (+ background)
        return terms

    def _weights(self, labels: Tensor) -> Tensor:
        """Per-positive weight from its 1-based class label (ones without class_weights)."""
        if self.class_weights is None:
            return torch.ones(labels.shape, device=labels.device)
        table = torch.tensor([0.0, *self.class_weights], device=labels.device)
        return table[labels]

    def _ssd(self, logits: Tensor, labels: Tensor, positive: Tensor, negative: Tensor,
             n_matched: Tensor, weight: Tensor) -> dict[str, Tensor]:
        ce = F.cross_entropy(logits.flatten(0, 1), labels.flatten(),
                             reduction="none").view(labels.shape)  # (N, A)
        loss_cls = (ce[positive] * weight).sum() / n_matched  # eq. 3.3
        # Hard negatives: per image, the negatives the model is most wrong about.
        mined = torch.where(negative, ce.detach(), torch.full_like(ce, -1.0))
        rank = mined.argsort(dim=1, descending=True).argsort(dim=1)  # (N, A) 0 = hardest
        quota = (positive.sum(dim=1) * self.negatives_per_positive).long()
        quota = quota.clamp(min=self.min_negatives)
        hard = negative & (rank < quota[:, None])
        loss_bg = ce[hard].sum() / n_matched
        return {"loss_cls": loss_cls, "loss_bg": loss_bg}

    def _focal(self, logits: Tensor, labels: Tensor, positive: Tensor, negative: Tensor,
               n_matched: Tensor, weight: Tensor) -> dict[str, Tensor]:
        ce = F.cross_entropy(logits.flatten(0, 1), labels.flatten(),
                             reduction="none").view(labels.shape)  # (N, A) = -log p_true
        focal = (1 - torch.exp(-ce)) ** self.focal_gamma * ce
        loss_cls = (focal[positive] * weight).sum() / n_matched
        loss_bg = focal[negative].sum() / n_matched
        return {"loss_cls": loss_cls, "loss_bg": loss_bg}

    def _squeezedet(self, logits: Tensor, labels: Tensor, positive: Tensor, negative: Tensor,
                    n_matched: Tensor, iou: Tensor, weight: Tensor) -> dict[str, Tensor]:
        objectness = torch.sigmoid(logits[..., 0])
        loss_cls = (F.cross_entropy(logits[..., 1:][positive], labels[positive] - 1,
                                    reduction="none") * weight).sum() / n_matched
        loss_obj = self.objectness_positive * ((objectness[positive] - iou) ** 2).sum() \
            / n_matched
        n_negative = global_count(negative.sum()).clamp(min=1)
        loss_bg = self.objectness_negative * (objectness[negative] ** 2).sum() / n_negative
        return {"loss_cls": loss_cls, "loss_obj": loss_obj, "loss_bg": loss_bg}
