"""The temporal detector: a frozen still-image detector plus a recurrent refinement.

``TemporalDetector(detector, config)``; variants (``config.variant``):
- ``base``: the detector alone (the document's Base rows);
- ``D`` / ``F`` / ``FD``: the slot LSTM of ``video.slots`` on the detector's top-K pre-NMS
  candidates, then the detector's own NMS (``Postprocess``);
- ``convlstm``: LSTM-SSD's Bottleneck ConvLSTM on the tap feeding the head (``video.convlstm``).

Streaming use is online only: ``reset()`` at a sequence start, then ``model(images)`` once
per frame in order (eval mode); it returns one ``{boxes, scores, labels}`` dict per image like
the detector. Training runs ``frame(images, state)`` over the M frames of a clip and
back-propagates through all of them (truncated BPTT: the state starts from zero at each
clip). The detector's weights never change: they are frozen and kept in eval mode.

The checkpoint holds the detector's weights and config too, so ``roadsight.load`` rebuilds
the whole model from one file (``build_from_config``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from roadsight.core.config import config_from_dict
from roadsight.core.errors import ConfigError
from roadsight.detect.model import Detector, rescale
from roadsight.detect.model import build_from_config as build_detector_from_config
from roadsight.detect.postprocess import class_scores
from roadsight.video.candidates import FrameCandidates, extract_candidates
from roadsight.video.convlstm import BottleneckConvLSTM
from roadsight.video.slots import VARIANTS, SlotLSTM, SlotOutput

MODEL_VARIANTS = ("base", *VARIANTS, "convlstm")


@dataclass
class VideoModelConfig:
    """The temporal part; the detector's own config is stored beside it.

    ``top_k`` slots: SqueezeDet's 64 pre-NMS boxes. Measured on the synthetic val sequences
    with the demo's old one-tap detector, the untrained (identity) refiner at 64 slots scores
    Base's mAP within 0.01 (22.50 vs 22.51), and with its two-tap FPN focal-loss successor
    32.73 vs 32.52 (24 sequences, 16 val): the slots do not cut the detector's recall, and 4x
    more slots would make every step 4x dearer for nothing.
    """

    variant: str = "FD"
    top_k: int = 64
    tap: str | None = None      # detector tap for F / ConvLSTM (None: the deepest)
    hidden: int = 128
    feature_dim: int = 64
    roi_size: int = 3
    carry_iou: float = 0.3
    conv_hidden: int = 64
    conv_bottleneck: int = 64


class TemporalDetector(nn.Module):
    """Frozen detector + recurrent refinement (module docstring for the contract)."""

    def __init__(self, detector: Detector, config: VideoModelConfig) -> None:
        super().__init__()
        if config.variant not in MODEL_VARIANTS:
            raise ValueError(f"variant must be one of {MODEL_VARIANTS}, not {config.variant!r}")
        self.detector = detector
        self.config = config
        for parameter in detector.parameters():
            parameter.requires_grad_(False)
        self.tap = config.tap or detector.backbone.deepest_tap
        channels = detector.tap_channels[self.tap]
        self.refiner = None
        self.convlstm = None
        if config.variant in VARIANTS:
            self.refiner = SlotLSTM(config.variant, len(detector.classes), channels,
                                    config.hidden, config.feature_dim, config.roi_size,
                                    config.carry_iou)
        elif config.variant == "convlstm":
            if len(detector.backbone.taps) != 1:
                raise ConfigError("the ConvLSTM variant needs a one-tap detector (it replaces "
                                  f"the tap feeding the head); this one has "
                                  f"{detector.backbone.taps}: train one with "
                                  f"model.backbone.taps=[...] naming one tap, or leave "
                                  f"convlstm out of the variants")
            self.convlstm = BottleneckConvLSTM(channels, config.conv_hidden,
                                               config.conv_bottleneck)
        self._state: Any = None

    def train(self, mode: bool = True) -> TemporalDetector:
        super().train(mode)
        self.detector.eval()   # frozen: BatchNorm statistics and dropout stay as trained
        return self

    def reset(self) -> None:
        """Forget the past: call at the start of every sequence."""
        self._state = None

    # ------------------------------------------------------------------ one frame, functional

    def observe(self, images: Tensor) -> FrameCandidates:
        """The frozen part: the detector's candidates and tap features (no gradients).

        A pure function of the image, so it can be computed once and cached for training.
        """
        return extract_candidates(self.detector, images, self.config.top_k, self.tap)

    def refine(self, candidates: FrameCandidates, state: Any) -> tuple[dict[str, Any], Any]:
        """The trained part on one frame's observation; returns raw outputs and the next state.

        Slot variants: ``{"candidates", "slots"}``; ConvLSTM: ``{"deltas", "logits",
        "anchors"}`` as the detector's ``raw`` (the recurrent tap goes through the frozen
        head, gradients flow through it to the ConvLSTM).
        """
        if self.convlstm is not None:
            features, state = self.convlstm(candidates.features, state)
            det = self.detector
            deltas, logits, sizes = det.head({self.tap: features})
            anchors = det.anchors(sizes, tuple(det.input_size))
            return {"deltas": deltas, "logits": logits, "anchors": anchors}, state
        if self.refiner is None:
            return {"candidates": candidates, "slots": None}, None
        slots, state = self.refiner(candidates, state)
        return {"candidates": candidates, "slots": slots}, state

    def frame(self, images: Tensor, state: Any) -> tuple[dict[str, Any], Any]:
        """``refine(observe(images), state)``: one frame, as training and streaming use it."""
        return self.refine(self.observe(images), state)

    # ------------------------------------------------------------------ streaming inference

    def detections(self, outputs: dict[str, Any],
                   original_sizes: list[tuple[int, int]]) -> list[dict[str, Tensor]]:
        """NMS'd ``{boxes, scores, labels}`` per image, boxes in ``original_sizes`` pixels."""
        det = self.detector
        size = tuple(det.input_size)
        if "deltas" in outputs:
            boxes = det.decode(outputs["deltas"], outputs["anchors"])
            scores = class_scores(outputs["logits"], det.loss.background)
        else:
            slots: SlotOutput | None = outputs["slots"]
            candidates: FrameCandidates = outputs["candidates"]
            boxes = candidates.boxes if slots is None else slots.boxes
            scores = candidates.scores if slots is None else slots.scores
        found = det.postprocess(boxes, scores, size)
        return [rescale(d, size, s) for d, s in zip(found, original_sizes, strict=True)]

    @torch.no_grad()
    def forward(self, images: Tensor, original_sizes: list[tuple[int, int]] | None = None,
                ) -> list[dict[str, Tensor]]:
        """Next frame of the current sequence (B streams in lock-step); see ``reset``."""
        if self.config.variant == "base":
            return self.detector(images, original_sizes=original_sizes)
        sizes = original_sizes or [tuple(images.shape[-2:])] * images.shape[0]
        return self.forward_observed(self.observe(images), sizes)

    @torch.no_grad()
    def forward_observed(self, candidates: FrameCandidates,
                         original_sizes: list[tuple[int, int]]) -> list[dict[str, Tensor]]:
        """``forward`` on an observation already made (``observe(images)``), same result.

        The frozen detector's part is the same for every model built on it, so scoring many
        temporal models on one val split can observe each frame once (``video.compare``).
        """
        outputs, self._state = self.refine(candidates, self._state)
        return self.detections(outputs, original_sizes)


def build_temporal(detector_config: dict[str, Any], video: VideoModelConfig) -> TemporalDetector:
    """A temporal model around an untrained detector built from ``detector_config``."""
    return TemporalDetector(build_detector_from_config(detector_config), video)


def build_from_config(config: dict[str, Any]) -> TemporalDetector:
    """Rebuild from a video checkpoint's config: ``{"detector": {...}, "model": {...}, ...}``.

    The detector's weights are part of the video checkpoint's state dict, so nothing is read
    from the detector's own checkpoint or downloaded.
    """
    video = config_from_dict(VideoModelConfig, config["model"], where="checkpoint config.model")
    return build_temporal(config["detector"], video)
