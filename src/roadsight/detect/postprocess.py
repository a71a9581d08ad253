"""From decoded boxes and score logits to final detections (the document's "refinement").

Per image: class scores, score threshold, the top ``pre_nms_top_k`` (anchor, class) pairs
(or, with ``top_k_per_class``, the top ``pre_nms_top_k`` anchors of each class, as SSD does),
per-class NMS (``batched_nms``, IoU 0.4 like SqueezeDet) and at most ``max_detections``
boxes, clipped to the image. SqueezeDet keeps its top 64 boxes before NMS; so do we by default.
The same code runs after the PyTorch model and after an ONNX Runtime session.

Two departures for models trained on few real frames, both off by default:
``box_voting`` (Gidaris & Komodakis, 2015): each box NMS keeps becomes the score-weighted mean
of the candidates of its class that overlap it by IoU >= ``box_voting``, itself included. Why:
such a model's boxes are found but loose — out of fold on the 40 real KITTI frames nearly every
Moderate car has a box at IoU 0.5, only a third at KITTI's 0.7, with the box edges scattered
about the truth without bias (std 0.15 of the car's width) — and averaging the neighbours NMS
would discard cancels part of that scatter. Written here because torchvision has no box voting.
``test_time_flip`` (read by ``Detector.predict_raw``): the mirrored image's predictions join
the candidates, so voting averages two views of every object. ``test_time_scales`` (also read
there): the image is also seen resized by each factor (e.g. ``[0.8125, 0.90625, 1, 1.125,
1.25]``; 1 is the image as is), every view's predictions join the candidates, and voting
averages more independent estimates of every box (Ultralytics' ``augment=True`` and
MMDetection's TTA do the same with merged views). Each view costs a pass of the network.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor
from torchvision.ops import batched_nms, box_iou, clip_boxes_to_image

# Background models whose column 0 is a softmax background class (detect.loss): they share the
# scores, the head's initial bias and everything downstream; only their training loss differs.
SOFTMAX_BACKGROUNDS = ("ssd", "focal")


def class_scores(logits: Tensor, background: str) -> Tensor:
    """``(N, A, 1+C) -> (N, A, C)`` per-class probabilities."""
    if background in SOFTMAX_BACKGROUNDS:
        return logits.softmax(dim=-1)[..., 1:]
    # SqueezeDet: P(class) = P(object) · P(class | object).
    return torch.sigmoid(logits[..., :1]) * logits[..., 1:].softmax(dim=-1)


@dataclass
class Postprocess:
    """Selects the final boxes; labels are 1-based (0 is background), as in torchvision."""

    score_threshold: float = 0.01
    pre_nms_top_k: int = 64
    nms_iou: float = 0.4
    max_detections: int = 64
    # Why per class: a young model scores dozens of duplicates of each car above every
    # pedestrian, and a shared top-k of 256 then holds no pedestrian at all (the demo's model:
    # highest pedestrian probability 0.07 on val frames, next to cars at 1.0).
    top_k_per_class: bool = False
    box_voting: float = 0.0
    test_time_flip: bool = False
    test_time_scales: list[float] = field(default_factory=lambda: [1.0])

    def __call__(self, boxes: Tensor, scores: Tensor, image_size: tuple[int, int]
                 ) -> list[dict[str, Tensor]]:
        """``boxes (N, A, 4)`` in input pixels, ``scores (N, A, C)``, ``image_size (H, W)``."""
        return self.merged([(boxes, scores)], image_size)

    def merged(self, outputs: Sequence[tuple[Tensor, Tensor]], image_size: tuple[int, int]
               ) -> list[dict[str, Tensor]]:
        """Detections from several models' ``(boxes, scores)`` on the same images (an
        ensemble, ``detect.predictor.EnsemblePredictor``): each model's own candidates (its
        top-k), then one NMS and one box vote over all of them, so the models' boxes of an
        object are averaged like the test-time views' are. One model is :meth:`__call__`."""
        out = []
        for i in range(len(outputs[0][0])):
            picked = [self._picked(boxes[i], scores[i], image_size) for boxes, scores in outputs]
            b, s, label = (torch.cat(parts) for parts in zip(*picked, strict=True))
            kept = batched_nms(b, s, label, self.nms_iou)[: self.max_detections]
            kept_boxes = b[kept]
            if self.box_voting > 0:
                kept_boxes = vote_boxes(kept_boxes, label[kept], b, s, label, self.box_voting)
            out.append({"boxes": kept_boxes, "scores": s[kept], "labels": label[kept] + 1})
        return out

    def _picked(self, img_boxes: Tensor, img_scores: Tensor, image_size: tuple[int, int]
                ) -> tuple[Tensor, Tensor, Tensor]:
        """One image's candidates: boxes clipped to the image (empty ones dropped), their
        scores and 0-based labels."""
        num_classes = img_scores.shape[-1]
        flat = img_scores.flatten()  # (A*C,) anchor-major
        keep = self._candidates(flat, num_classes)
        anchor, label = keep // num_classes, keep % num_classes
        b = clip_boxes_to_image(img_boxes[anchor], image_size)
        s = flat[keep]
        valid = (b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])
        return b[valid], s[valid], label[valid]

    def _candidates(self, flat: Tensor, num_classes: int) -> Tensor:
        """Indices into ``flat`` (anchor-major ``A*C`` scores) above the threshold, best first:
        the top ``pre_nms_top_k`` overall, or of each class with ``top_k_per_class``."""
        keep = torch.nonzero(flat > self.score_threshold).squeeze(1)
        if not self.top_k_per_class:
            return keep[flat[keep].topk(min(self.pre_nms_top_k, keep.numel())).indices]
        chosen = []
        for c in range(num_classes):
            mine = keep[keep % num_classes == c]
            chosen.append(mine[flat[mine].topk(min(self.pre_nms_top_k, mine.numel())).indices])
        return torch.cat(chosen)


def vote_boxes(kept: Tensor, kept_labels: Tensor, boxes: Tensor, scores: Tensor,
               labels: Tensor, min_iou: float) -> Tensor:
    """Each ``kept`` box replaced by the ``scores``-weighted mean of the ``boxes`` of its label
    that overlap it by IoU >= ``min_iou`` (the kept box is among ``boxes``, so the weights of
    each row never all vanish)."""
    if not len(kept):
        return kept
    near = (box_iou(kept, boxes) >= min_iou) & (kept_labels[:, None] == labels[None, :])
    weights = near * scores[None, :]
    return (weights @ boxes) / weights.sum(dim=1, keepdim=True)
