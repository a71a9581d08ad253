"""The one-stage detector of chapter 3, assembled from swappable parts (torchvision SSD style).

``Detector(backbone, anchors, head, coder, matcher, loss, postprocess)``; ``build_detector``
makes one from a :class:`ModelConfig` and ``build_from_config`` from a checkpoint's config dict
(``roadsight.load``).
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torchvision.models.detection._utils import BoxCoder

from roadsight.core.config import config_from_dict
from roadsight.detect.anchors import AnchorGrid, densify_shapes, split_anchors_by_scale
from roadsight.detect.backbones import Backbone, build_backbone
from roadsight.detect.config import ModelConfig
from roadsight.detect.head import PredictionHead, group_taps_by_stride
from roadsight.detect.loss import DetectionLoss
from roadsight.detect.matcher import Matcher
from roadsight.detect.neck import TopDownFusion
from roadsight.detect.postprocess import SOFTMAX_BACKGROUNDS, Postprocess, class_scores

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class Detector(nn.Module):
    """One-stage anchor-based detector.

    Input: ``images`` float ``B×3×H×W`` RGB in [0, 1], any H×W: they are resized to
    ``input_size`` and normalized here, so callers (and an ONNX export) pass plain images.
    Training (``model.train()``, ``targets`` given): returns ``{"loss", "loss_cls", "loss_bg",
    "loss_box", ...}``; targets are dicts with ``boxes`` (G×4 x1 y1 x2 y2 in *input_size*
    pixels), ``labels`` (G, 1-based class index) and optionally ``ignore`` (M×4 regions that
    give no negatives). Evaluation: a list of ``{boxes, scores, labels}`` per image, boxes in
    the pixels of ``original_sizes`` (default: the size of ``images`` as passed in).

    Args:
        backbone: returns the named taps (``detect.backbones``).
        anchors: anchor grid per prediction map (``detect.anchors.AnchorGrid``).
        head: 3×3 prediction convs (``detect.head.PredictionHead``).
        coder: eq. 3.1 box parametrisation (torchvision ``BoxCoder``).
        matcher: anchor-to-ground-truth assignment (``detect.matcher.Matcher``).
        loss: eq. 3.2–3.6 plus background (``detect.loss.DetectionLoss``).
        postprocess: threshold, top-k, per-class NMS (``detect.postprocess.Postprocess``).
        input_size: network input (height, width).
        classes: class names, index i+1 in the labels.
    """

    def __init__(self, backbone: Backbone, anchors: AnchorGrid, head: PredictionHead,
                 coder: BoxCoder, matcher: Matcher, loss: DetectionLoss,
                 postprocess: Postprocess, input_size: tuple[int, int],
                 classes: list[str], neck: nn.Module | None = None) -> None:
        super().__init__()
        self.backbone = backbone
        # Identity passes the taps' dict through unchanged (no fusion, no parameters).
        self.neck = neck if neck is not None else nn.Identity()
        # Channels of each map the head (and the temporal models) read, after the neck.
        self.tap_channels = dict(getattr(neck, "channels", backbone.channels))
        self.anchors = anchors
        self.head = head
        self.coder = coder
        self.matcher = matcher
        self.loss = loss
        self.postprocess = postprocess
        self.input_size = tuple(input_size)
        self.classes = list(classes)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1),
                             persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1),
                             persistent=False)

    def raw(self, images: Tensor, size: tuple[int, int] | None = None
            ) -> tuple[Tensor, Tensor, Tensor]:
        """Network part: ``(B, 3, H, W)`` -> deltas ``(B, A, 4)``, logits ``(B, A, 1+C)``,
        anchors ``(A, 4)``, all at ``size`` (default ``input_size``)."""
        size = self.input_size if size is None else tuple(size)
        images = resized(images, size)
        _, deltas, logits, sizes = self.maps((images - self.mean) / self.std)
        return deltas, logits, self.anchors(sizes, size)

    def predict_raw(self, images: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """What inference decodes: :meth:`raw`, and with ``postprocess.test_time_scales`` /
        ``test_time_flip`` the predictions of every resized and mirrored view appended as more
        anchors (``(B, views·A, ...)``, scale by scale, each scale plain then mirrored).

        Each view is put back in the ``input_size`` frame *before* decoding — anchors scaled
        by ``input_size / view size`` (and mirrored about the vertical centre line, x offsets
        negated): the offsets are relative to the anchor, so an anchor mapped by a scaling
        decodes to the box mapped the same way. Decoding, scores, NMS and the ONNX graph (which
        decodes inside) then handle them like any other anchors. Training reads :meth:`raw`
        only, and so do the temporal models' candidates (``maps``).
        """
        post = self.postprocess
        height, width = self.input_size
        images = resized(images, self.input_size)  # the frame every view is mapped back to
        views = []
        for scale in post.test_time_scales:
            size = (round(height * scale), round(width * scale))
            views.append(self._view(images, size, mirror=False))
            if post.test_time_flip:
                views.append(self._view(images, size, mirror=True))
        if len(views) == 1:
            return views[0]
        deltas, logits, anchors = zip(*views, strict=True)
        return torch.cat(deltas, dim=1), torch.cat(logits, dim=1), torch.cat(anchors)

    def _view(self, images: Tensor, size: tuple[int, int], mirror: bool
              ) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`raw` of ``images`` resized to ``size`` (and mirrored), anchors and offsets
        mapped back to the ``input_size`` frame of ``images``."""
        if tuple(images.shape[-2:]) != size:
            # Without antialiasing, unlike the input resize: ONNX (opset 17) has no
            # antialiased resize, and the views are within 0.8-1.25x, where it barely matters.
            images = F.interpolate(images, size=size, mode="bilinear", align_corners=False)
        deltas, logits, anchors = self.raw(images.flip(-1) if mirror else images, size)
        if mirror:
            w = size[1]
            anchors = torch.stack([w - anchors[:, 2], anchors[:, 1],
                                   w - anchors[:, 0], anchors[:, 3]], dim=1)
            deltas = deltas * deltas.new_tensor([-1.0, 1.0, 1.0, 1.0])
        if size != self.input_size:
            sy, sx = self.input_size[0] / size[0], self.input_size[1] / size[1]
            anchors = anchors * anchors.new_tensor([sx, sy, sx, sy])
        return deltas, logits, anchors

    def maps(self, x: Tensor) -> tuple[dict[str, Tensor], Tensor, Tensor, list[tuple[int, int]]]:
        """Normalised input -> the maps the head reads (after the neck), its deltas, logits and
        map sizes: the one path :meth:`raw` and the temporal models' candidates share."""
        features = self.neck(self.backbone(x))
        deltas, logits, sizes = self.head(features)
        return features, deltas, logits, sizes

    def decode(self, deltas: Tensor, anchors: Tensor) -> Tensor:
        """Eq. 3.1: offsets ``(B, A, 4)`` on anchors ``(A, 4)`` -> boxes ``(B, A, 4)``."""
        b = deltas.shape[0]
        flat = self.coder.decode_single(deltas.reshape(-1, 4), anchors.repeat(b, 1))
        return flat.view(b, -1, 4)

    def forward(self, images: Tensor, targets: list[dict[str, Tensor]] | None = None,
                original_sizes: list[tuple[int, int]] | None = None) -> Any:
        passed_size = tuple(images.shape[-2:])
        deltas, logits, anchors = self.raw(images) if self.training else self.predict_raw(images)
        if self.training:
            if targets is None:
                raise ValueError("training mode needs targets")
            matches = torch.stack([self.matcher(anchors, t["boxes"], t.get("ignore"))
                                   for t in targets])
            return self.loss(deltas, logits, anchors, matches, targets, self.coder)
        return self.detections(deltas, logits, anchors,
                               original_sizes or [passed_size] * len(images))

    def detections(self, deltas: Tensor, logits: Tensor, anchors: Tensor,
                   sizes: list[tuple[int, int]]) -> list[dict[str, Tensor]]:
        """Post-processing of :meth:`raw`'s outputs: decode (eq. 3.1), class scores, NMS, and
        boxes in the pixels of each image's ``(H, W)`` in ``sizes``."""
        detections = self.postprocess(*self.boxes_and_scores(deltas, logits, anchors),
                                      self.input_size)
        return [rescale(d, self.input_size, size) for d, size in zip(detections, sizes,
                                                                      strict=True)]

    def boxes_and_scores(self, deltas: Tensor, logits: Tensor, anchors: Tensor
                         ) -> tuple[Tensor, Tensor]:
        """:meth:`raw`'s outputs as decoded boxes ``(B, A, 4)`` in input pixels and class
        scores ``(B, A, C)``: what :class:`Postprocess` reads (an ensemble merges several)."""
        return self.decode(deltas, anchors), class_scores(logits, self.loss.background)


def resized(images: Tensor, size: tuple[int, int]) -> Tensor:
    """``images`` at ``(H, W)`` ``size``, antialiased like the training resize
    (``datasets.transforms``), so a 2x downscale looks the same at training and at test time."""
    if tuple(images.shape[-2:]) == tuple(size):
        return images
    return F.interpolate(images, size=size, mode="bilinear", align_corners=False, antialias=True)


def rescale(detection: dict[str, Tensor], from_size: tuple[int, int],
            to_size: tuple[int, int]) -> dict[str, Tensor]:
    """Map boxes from network-input pixels back to the original image's pixels."""
    sy, sx = to_size[0] / from_size[0], to_size[1] / from_size[1]
    scale = torch.tensor([sx, sy, sx, sy], dtype=detection["boxes"].dtype,
                         device=detection["boxes"].device)
    return {**detection, "boxes": detection["boxes"] * scale}


def build_detector(config: ModelConfig, weights: str | None = "config") -> Detector:
    """Assemble a :class:`Detector`; ``weights`` overrides ``config.backbone.weights``."""
    if config.anchors is None:
        raise ValueError("anchors are not set (None means: compute them by k-means first)")
    bb = config.backbone
    backbone = build_backbone(bb.name, bb.taps, bb.weights if weights == "config" else weights,
                              bb.batch_norm, bb.wide)
    neck = TopDownFusion(backbone, config.fpn_channels) if config.fpn_channels > 0 else None
    groups = group_taps_by_stride(bb.taps, backbone.strides)
    strides = [backbone.strides[g[0]] for g in groups]
    dense = [densify_shapes(s, stride, config.anchor_densify)
             for s, stride in zip(split_anchors_by_scale(config.anchors, strides), strides,
                                  strict=True)]
    # Taps of one group share their stride and their layers' offset (same pooling history).
    anchors = AnchorGrid([d[0] for d in dense], strides, [backbone.offsets[g[0]] for g in groups],
                         [d[1] for d in dense])
    num_classes = len(config.classes)
    prior = 0.99  # initial P(background): training starts from "nothing here"
    if config.loss.background in SOFTMAX_BACKGROUNDS:
        column0_bias = math.log(prior * num_classes / (1 - prior))
    else:
        column0_bias = -math.log(prior / (1 - prior))
    head = PredictionHead(groups, neck.channels if neck else backbone.channels,
                          anchors.anchors_per_cell(), num_classes,
                          config.head_dropout, column0_bias)
    coder = BoxCoder(weights=tuple(config.coder_weights))
    width, height = config.input_size
    return Detector(backbone, anchors, head, coder, config.matcher, config.loss,
                    config.postprocess, (height, width), config.classes, neck)


def model_config_of(config: dict[str, Any]) -> ModelConfig:
    """The model part of a saved config (a full training config or a model config)."""
    data = config.get("model", config)
    return config_from_dict(ModelConfig, data, where="checkpoint config.model")


def build_from_config(config: dict[str, Any]) -> Detector:
    """Rebuild the network from a checkpoint's config; the weights come from the checkpoint,
    so nothing is downloaded."""
    return build_detector(model_config_of(config), weights=None)

