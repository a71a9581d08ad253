"""Training the detector: the document's recipe on top of the shared loop (``core.trainer``).

SGD with momentum, lr halved every ``lr_step`` steps (optionally after a linear warm-up, which
training from scratch with BatchNorm likes), the batch of each step a pure function of
``(seed, step)``, and periodic KITTI evaluation of the validation split with the official
protocol. Anchors set to None are computed here by k-means on the training labels and stored
in the saved config, so the checkpoint rebuilds the same model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from roadsight.core.config import config_to_dict
from roadsight.core.errors import ConfigError, RoadsightError
from roadsight.core.resume import check_resume, saved_config
from roadsight.core.seeding import seed_everything
from roadsight.core.trainer import FitResult, fit
from roadsight.datasets.copy_paste import crop_bank
from roadsight.datasets.detection import DetectionFrames
from roadsight.datasets.mixed import MixedBatches, normalise_mix
from roadsight.detect.anchors import anchors_kmeans
from roadsight.detect.config import DetectConfig, check_detect_config
from roadsight.detect.evaluate import evaluate_predictor, metrics_of
from roadsight.detect.init import init_weights
from roadsight.detect.model import build_detector
from roadsight.detect.predictor import TorchPredictor
from roadsight.detect.pretrain import pretrained_checkpoints, pretraining_score
from roadsight.detect.synthetic_cache import synthetic_root
from roadsight.formats.kitti_object import KittiObjectRoot


def label_sizes(frames: DetectionFrames) -> np.ndarray:
    """(w, h) of every trainable ground-truth box, in network-input pixels."""
    sizes = []
    for i in range(len(frames)):
        labels = frames.labels(i)
        keep = np.isin(labels.type, frames.classes)
        if not keep.any():
            continue
        h, w = frames.image(i).shape[:2]
        box = labels.bbox[keep]
        sizes.append(np.stack([(box[:, 2] - box[:, 0]) * frames.width / w,
                               (box[:, 3] - box[:, 1]) * frames.height / h], axis=1))
    return np.concatenate(sizes) if sizes else np.empty((0, 2))


def kmeans_anchors(frames: DetectionFrames | Sequence[DetectionFrames], k: int,
                   distance: str = "iou", seed: int = 0, k_name: str = "model.anchors_k",
                   restarts: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(box sizes, k-means anchor shapes) of the labels of ``frames`` (one set or several
    roots'); too few boxes is a user error that says how many there are, how many are needed
    and what to change."""
    sets = [frames] if isinstance(frames, DetectionFrames) else list(frames)
    sizes = np.concatenate([label_sizes(f) for f in sets])
    if len(sizes) < k:
        roots = ", ".join(str(f.root.root) for f in sets)
        raise ConfigError(
            f"{roots}: k-means anchors need at least {k} boxes ({k_name}={k}), but the "
            f"{sum(len(f) for f in sets)} frames used hold {len(sizes)} boxes of "
            f"{', '.join(sets[0].classes)}: label more frames, lower {k_name}, or give the "
            f"anchors (model.anchors, e.g. from a larger set with `roadsight detect anchors`)")
    return sizes, anchors_kmeans(sizes, k, distance, seed, restarts=restarts)


def with_kmeans_anchors(config: DetectConfig, frames: Sequence[DetectionFrames]
                        ) -> DetectConfig:
    """``config`` with ``model.anchors`` set to k-means shapes of ``frames``' labels."""
    _, shapes = kmeans_anchors(list(frames), config.model.anchors_k, seed=config.seed)
    return replace(config, model=replace(config.model, anchors=np.round(shapes, 2).tolist()))


def anchors_for_pretraining(config: DetectConfig, synthetic_frames: DetectionFrames,
                            data_frames: Sequence[DetectionFrames]) -> DetectConfig:
    """``config`` with the anchors its synthetic pretraining is to learn set: k-means on the
    synthetic train frames ``synthetic_frames`` (``data.synthetic.anchors_from: all``; with
    ``pretrain_steps`` 0 there is no pretraining and ``train`` runs it on every root later), or
    on the ``--data`` roots' train frames ``data_frames`` (``anchors_from: data``); else
    unchanged. Why before the pretraining: its config, and so its cache key, then holds the
    anchors, and a cached pretraining is only reused by runs with the anchors it learnt (one
    learnt on the shapes of an older k-means is not). ``train`` passes the frames it trains on,
    so their labels and images are read once (``DetectionFrames`` caches them)."""
    spec = config.data.synthetic
    if spec is None or config.model.anchors is not None:
        return config
    if spec.anchors_from == "data":
        return with_kmeans_anchors(config, data_frames)
    if spec.pretrain_steps > 0:
        return with_kmeans_anchors(config, [synthetic_frames])
    return config


def pretraining_of(config: DetectConfig, frames: Sequence[DetectionFrames], device: str = "cpu",
                   progress: bool = True) -> tuple[DetectConfig, Path | None]:
    """``config`` with the anchors its synthetic pretraining learns, and that pretraining's
    last checkpoint (trained now unless cached; None when the config has none). ``frames``:
    the run's training frames, the synthetic root's first (``training_roots``' order). With
    ``data.synthetic.pretrain_candidates`` > 1, the best of that many on the synthetic val
    frames (``detect.pretrain``), with its anchors. Why one function: a run's start (``train``)
    and the scoring of its pretraining alone (``detect cv --zero-shot``) must find the same
    cached pretraining."""
    spec = config.data.synthetic
    if spec is None or spec.pretrain_steps <= 0:
        return anchors_for_pretraining(config, frames[0], frames[1:]), None
    candidates = [anchors_for_pretraining(replace(config, seed=config.seed + i), frames[0],
                                          frames[1:])
                  for i in range(spec.pretrain_candidates)]
    checkpoints = pretrained_checkpoints(candidates, device, progress)
    scores = [pretraining_score(c) for c in checkpoints]
    best = int(np.argmax(scores))  # the first of equals: one candidate is the run's own
    if progress and len(candidates) > 1:
        listed = ", ".join(f"seed {c.seed} {s:.2f}" for c, s in zip(candidates, scores,
                                                                    strict=True))
        print(f"synthetic pretrainings, mean AP|R40 on synthetic val: {listed}; starting "
              f"from seed {candidates[best].seed}'s", flush=True)
    chosen = replace(config, model=replace(config.model,
                                           anchors=candidates[best].model.anchors))
    return chosen, checkpoints[best]


def with_saved_anchors(config: DetectConfig, run_dir: str | Path) -> DetectConfig:
    """``config`` with ``model.anchors: null`` replaced by the anchors the run in ``run_dir``
    saved, when it has a checkpoint. Why: k-means anchors are resolved once, at the run's
    start, and are part of the run like its RNG; a resume with the same config (``detect cv``
    continuing an interrupted fold) would otherwise differ from the saved run in
    ``model.anchors`` and be refused."""
    saved = saved_config(run_dir)
    if config.model.anchors is not None or saved is None:
        return config
    anchors = saved.get("model", {}).get("anchors")
    return replace(config, model=replace(config.model, anchors=anchors))


def lr_lambda(config: DetectConfig):
    """Multiplier of the base lr at a step: warm-up, then ``lr_gamma`` every ``lr_step`` or
    a cosine down to 0 at ``loop.steps``."""
    optim = config.optim
    total = config.loop.steps

    def factor(step: int) -> float:
        warm = min(1.0, (step + 1) / optim.warmup_steps) if optim.warmup_steps else 1.0
        if optim.schedule == "cosine":
            done = min(1.0, max(0, step - optim.warmup_steps) / max(1, total - optim.warmup_steps))
            return warm * 0.5 * (1 + math.cos(math.pi * done))
        return warm * optim.lr_gamma ** (step // optim.lr_step)
    return factor


def make_optimizer(config: DetectConfig, model: torch.nn.Module) -> torch.optim.Optimizer:
    """SGD with momentum (the document's) or AdamW; no weight decay on BatchNorm and biases
    for AdamW, whose decoupled decay would otherwise shrink the normalisation scales."""
    optim = config.optim
    if optim.name == "sgd":
        return torch.optim.SGD(model.parameters(), lr=optim.lr, momentum=optim.momentum,
                               weight_decay=optim.weight_decay)
    if optim.name == "adamw":
        decay = [p for p in model.parameters() if p.ndim > 1]
        rest = [p for p in model.parameters() if p.ndim <= 1]
        return torch.optim.AdamW([{"params": decay, "weight_decay": optim.weight_decay},
                                  {"params": rest, "weight_decay": 0.0}],
                                 lr=optim.lr, betas=(optim.momentum, 0.999))
    raise ValueError(f"unknown optimizer {optim.name!r} (sgd or adamw)")


def detection_frames(config: DetectConfig, data: Path, split: str) -> DetectionFrames:
    """``data``'s ``split`` frames at ``config``'s input size and classes, as training reads
    them."""
    m = config.model
    # Without ImageSets/<split>.txt every frame is used (said in the CLI's output).
    chosen = split if KittiObjectRoot(data).split_path(split).exists() else "all"
    return DetectionFrames(data, m.classes, m.input_size, split=chosen,
                           min_height=config.data.min_height, cache_mb=config.data.cache_mb)


def training_roots(config: DetectConfig, data: Sequence[Path], progress: bool = True
                   ) -> tuple[list[Path], np.ndarray]:
    """The roots one batch draws from and each one's share: ``data.synthetic`` (rendered on
    first use) takes its ``share``, the ``--data`` roots the rest in ``data.mix``."""
    weights = normalise_mix(config.data.mix, len(data))
    spec = config.data.synthetic
    if spec is None:
        return list(data), weights
    if not 0 <= spec.share < 1:
        raise ConfigError(f"data.synthetic.share {spec.share}: must be in [0, 1)")
    root = synthetic_root(spec, progress)
    return [root, *data], np.concatenate([[spec.share], (1 - spec.share) * weights])


def train(config: DetectConfig, data: str | Path | Sequence[str | Path], run_dir: str | Path, *,
          resume: bool = False, init: str | Path | None = None, device: str = "cpu",
          progress: bool = True) -> tuple[FitResult, DetectConfig]:
    """Train on the train splits of ``data``'s roots (all frames without one), mixed per
    ``config.data``; evaluate on the first root's val split. ``init``: start from the weights
    of a whole detector checkpoint (``detect.init``)."""
    check_detect_config(config)
    if resume:
        config = with_saved_anchors(config, run_dir)
        check_resume(run_dir, config_to_dict(config))
    seed_everything(config.seed)
    data = [Path(data)] if isinstance(data, (str, Path)) else [Path(d) for d in data]
    if not data:
        raise RoadsightError("no training data: give at least one --data root")
    roots, weights = training_roots(config, data, progress)
    train_frames = [detection_frames(config, root, config.data.train_split)
                    for root in roots]
    val_frames = detection_frames(config, data[0], config.data.val_split)
    state = None
    if init is None and not resume:  # a resumed run has its anchors (with_saved_anchors)
        config, init = pretraining_of(config, train_frames, device, progress)
    if init is not None and not resume:
        config, state = init_weights(config, init)
    if config.model.anchors is None:
        config = with_kmeans_anchors(config, train_frames)
    model = build_detector(config.model)
    if state is not None:
        model.load_state_dict(state)
    paste = config.data.augment.copy_paste
    if paste.prob > 0:
        # Real crops only: the --data roots' own train frames, never the synthetic ones.
        bank = crop_bank(train_frames[len(roots) - len(data):], paste)
        for frames in train_frames:
            frames.paste_bank = bank
    optimizer = make_optimizer(config, model)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lr_lambda(config))
    batches = MixedBatches(train_frames, weights, config.optim.batch_size, config.seed,
                           [config.data.augment] * len(train_frames))

    def loss_at(net, batch):
        images, targets = batch
        targets = [{k: v.to(device) for k, v in t.items()} for t in targets]
        return net(images.to(device), targets)

    def evaluate(net) -> dict[str, float]:
        result, _ = evaluate_predictor(TorchPredictor(net, device), val_frames,
                                       limit=config.data.val_max_frames)
        return metrics_of(result)

    result = fit(task="detect", run_dir=run_dir, model=model, optimizer=optimizer,
                 scheduler=scheduler, config=config_to_dict(config), loop=config.loop,
                 batch_at=batches, loss_at=loss_at, evaluate=evaluate, best_key="map_r40",
                 resume=resume, device=device, progress=progress)
    return result, config
