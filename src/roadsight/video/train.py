"""Phase 3 of the document: train the temporal part on clips, the detector frozen.

Each step takes a batch of clips (M consecutive frames, one augmentation per clip), runs the
model over the clip from a zero state and back-propagates the mean per-frame loss through
all M frames (truncated BPTT with window M). Slot variants use ``video.loss.SlotLoss``; the
ConvLSTM variant trains with the detector's own loss (matcher + eq. 3.2-3.6) on its refined
feature map. By default the frozen detector's outputs are computed once per frame and
augmented view and cached (``video.cache``). The shared loop (``core.trainer.fit``) does
checkpoints, exact resume and logs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch

from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.config import config_to_dict
from roadsight.core.errors import RoadsightError
from roadsight.core.resume import check_resume
from roadsight.core.seeding import seed_everything
from roadsight.core.trainer import FitResult, fit
from roadsight.datasets.clips import ClipBatches, TrackingClips
from roadsight.detect.model import build_from_config as build_detector
from roadsight.formats.kitti_tracking import KittiTrackingRoot, read_seqmap
from roadsight.video.cache import CachedClipBatches, CandidateCache
from roadsight.video.config import VideoConfig
from roadsight.video.evaluate import evaluate_temporal
from roadsight.video.loss import SlotLoss
from roadsight.video.model import TemporalDetector


def split_sequences(root: str | Path, split: str) -> dict[str, int]:
    """``{sequence: frame count}`` of ``ROOT/evaluate_tracking.seqmap.<split>``."""
    path = KittiTrackingRoot(root).seqmap_path(split)
    if not path.exists():
        raise RoadsightError(f"{path}: split seqmap not found (one row 'SSSS empty 000000 "
                             "NNNNNN' per sequence; the synthetic world writes "
                             "training_minus_val and val)")
    return {e.name: e.n_frames for e in read_seqmap(path)}


def lr_factor(config: VideoConfig):
    """Multiplier of ``optim.lr`` after a step: 1, or a cosine reaching 0 at ``loop.steps``."""
    total = max(1, config.loop.steps)

    def factor(step: int) -> float:
        if config.optim.schedule == "cosine":
            return 0.5 * (1 + math.cos(math.pi * min(1.0, step / total)))
        return 1.0
    return factor


def load_frozen_detector(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """The trained detector of a ``detect`` checkpoint and its saved config."""
    payload = load_checkpoint(path, task="detect")
    detector = build_detector(payload["config"])
    detector.load_state_dict(payload["model"])
    return detector.eval(), payload["config"]


def frame_loss(model: TemporalDetector, outputs: dict[str, Any],
               targets: list[dict[str, torch.Tensor]], slot_loss: SlotLoss,
               ) -> dict[str, torch.Tensor]:
    """The loss of one frame of a batch of clips."""
    if "deltas" in outputs:
        det = model.detector
        matches = torch.stack([det.matcher(outputs["anchors"], t["boxes"], t.get("ignore"))
                               for t in targets])
        return det.loss(outputs["deltas"], outputs["logits"], outputs["anchors"], matches,
                        targets, det.coder)
    return slot_loss(outputs["candidates"].boxes, outputs["slots"], targets)


def clip_loss(model: TemporalDetector, batch, slot_loss: SlotLoss,
              device: str) -> dict[str, torch.Tensor]:
    """Mean over the M frames of a clip batch, the state carried frame to frame.

    ``batch``: (images (B, M, 3, H, W), targets[b][t]) from ``ClipBatches``, or
    (M observations, targets[b][t]) from ``video.cache.CachedClipBatches``.
    """
    frames, targets = batch
    steps = len(frames) if isinstance(frames, list) else frames.shape[1]
    state, totals = None, {}
    for t in range(steps):
        frame_targets = [{k: v.to(device) for k, v in clip[t].items()} for clip in targets]
        if isinstance(frames, list):
            seen = frames[t]
            seen = dataclasses.replace(seen, boxes=seen.boxes.to(device),
                                       scores=seen.scores.to(device),
                                       features=seen.features.to(device))
        else:
            seen = model.observe(frames[:, t].to(device))
        outputs, state = model.refine(seen, state)
        for key, value in frame_loss(model, outputs, frame_targets, slot_loss).items():
            totals[key] = totals.get(key, 0.0) + value / steps
    return totals


def train_clips(config: VideoConfig, detector_config: dict[str, Any],
                data: str | Path) -> TrackingClips:
    """The clips of ``data``'s train split that ``config`` trains on."""
    train_seqs = split_sequences(data, config.data.train_split)
    m = detector_config.get("model", detector_config)
    return TrackingClips(data, list(train_seqs), m["classes"], m["input_size"],
                         config.data.clip_length, train_seqs, config.data.cache_mb)


def build_cache(config: VideoConfig, model: TemporalDetector, clips: TrackingClips,
                device: str = "cpu", progress: bool = True,
                plain_from: CandidateCache | None = None) -> CandidateCache:
    """The cached observations ``config`` trains on (``data.cached_views`` views of ``clips``).

    It depends on the seed, ``config.data`` and the model's frozen part only (``cache_key``),
    so the variants of one seed can share one (``video.compare``); ``plain_from``, a cache
    whose key differs only in the seed, lends its plain frames (``CandidateCache``).
    """
    return CandidateCache(model, clips, device, progress, views=config.data.cached_views,
                          augment=config.data.augment, seed=config.seed, plain_from=plain_from)


def cache_key(config: VideoConfig) -> tuple:
    """What a ``build_cache`` result depends on besides the detector and the data root:
    ``(seed, ...)``; two keys equal but for the seed share their plain frames."""
    return (config.seed, repr(config.data), config.model.top_k, config.model.tap)


def train(config: VideoConfig, detector_path: str | Path, data: str | Path,
          run_dir: str | Path, *, resume: bool = False, device: str = "cpu",
          progress: bool = True, cache: CandidateCache | None = None,
          validate: bool = True) -> tuple[FitResult, dict[str, Any]]:
    """Train ``config.model.variant`` on ``data``'s train split; evaluate on its val split.

    ``cache``: a ``build_cache`` result made for a config with this ``cache_key`` (else it is
    built here when ``data.cache_candidates``); ``validate=False`` skips the val evaluation
    at the end (a caller that scores the model itself).
    """
    if config.model.variant == "base":
        raise RoadsightError("variant 'base' is the detector alone: nothing to train "
                             "(use `roadsight video val` to score it)")
    seed_everything(config.seed)
    detector, detector_config = load_frozen_detector(detector_path)
    model = TemporalDetector(detector, config.model)
    val_seqs = split_sequences(data, config.data.val_split)
    full = {**config_to_dict(replace(config)), "detector": detector_config,
            "detector_checkpoint": str(detector_path)}
    if resume:
        check_resume(run_dir, full)
    clips = cache.clips if cache is not None else train_clips(config, detector_config, data)
    if config.data.cache_candidates:
        if cache is None:
            cache = build_cache(config, model, clips, device, progress)
        batches = CachedClipBatches(cache, config.optim.batch_size, config.seed)
    else:
        batches = ClipBatches(clips, config.optim.batch_size, config.seed, config.data.augment)
    trainable = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(trainable, lr=config.optim.lr,
                                 weight_decay=config.optim.weight_decay)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lr_factor(config))

    def evaluate(net) -> dict[str, float]:
        return evaluate_temporal(net, data, list(val_seqs), device, val_seqs)

    result = fit(task="video", run_dir=run_dir, model=model, optimizer=optimizer,
                 scheduler=scheduler,
                 config=full, loop=config.loop, batch_at=batches,
                 loss_at=lambda net, batch: clip_loss(net, batch, config.loss, device),
                 evaluate=evaluate if validate else None,
                 best_key="map_r40" if validate else None, resume=resume, device=device,
                 progress=progress)
    return result, full
