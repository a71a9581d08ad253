"""Train one chapter-5 model with the shared loop (truncated BPTT over N x M windows)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from roadsight.core.atomic import atomic_write_text
from roadsight.core.config import config_to_dict
from roadsight.core.device import resolve_device
from roadsight.core.distributed import is_main_process
from roadsight.core.errors import ConfigError, RoadsightError
from roadsight.core.resume import check_resume
from roadsight.core.seeding import seed_everything, step_rng
from roadsight.core.trainer import FitResult, fit
from roadsight.datasets.steering import (
    FrameStore,
    SteeringSequences,
    looks_keyboard_driven,
    smooth_steering,
    time_split,
)
from roadsight.drive.config import DriveConfig, ExposureConfig, check_drive_config
from roadsight.drive.evaluate import OpenLoopResult, evaluate_open_loop
from roadsight.drive.memory import bound_heap
from roadsight.drive.models import (
    LOSSES,
    SteeringModel,
    build_model,
    check_model_config,
    frames_to_tensor,
    steering_loss,
)
from roadsight.drive.plots import plot_steering_histograms, plot_steering_over_time
from roadsight.formats.udacity import DrivingLog, read_steering_log

TASK = "drive"


@dataclass
class TrainResult:
    """A finished run: where it is, and its held-out scores (None without a test block)."""

    run_dir: Path
    fit: FitResult
    test: OpenLoopResult | None
    model: SteeringModel
    train_median: float = 0.0  # median training label (as recorded): a baseline
    notes: tuple[str, ...] = ()  # things the user should hear once (keyboard data, no val)


def resolve_config(config: DriveConfig) -> DriveConfig:
    """Make the config self-consistent before it is saved (the saved one rebuilds the model)."""
    check_drive_config(config)
    model = check_model_config(dataclasses.replace(
        config.model, frame_size=tuple(config.sequences.frame_size)))
    if model.backbone.name == "vgg16" and model.backbone.weights is None:
        raise ConfigError("the vgg16 backbone is frozen: without pretrained weights it "
                          "learns nothing; pass --weights PATH (a torchvision vgg16 state "
                          "dict) or --weights imagenet")
    if config.loss not in LOSSES:
        raise ConfigError(f"loss: {config.loss!r} is not one of {', '.join(LOSSES)} "
                          "(mse = eq. 5.1)")
    if config.smooth_steering < 0:
        raise ConfigError(f"smooth_steering: {config.smooth_steering} s must be >= 0")
    e = config.exposure
    if not (0 <= e.own_start <= 1 and 0 <= e.own_end <= 1) or e.noise < 0:
        raise ConfigError(f"exposure: own_start/own_end must be shares in [0, 1] and noise "
                          f">= 0, not {e}")
    if config.optim.name not in ("adam", "sgd"):
        raise ConfigError(f"optim.name: {config.optim.name!r} is not 'adam' or 'sgd'")
    return dataclasses.replace(config, model=model)


def make_optimizer(model: torch.nn.Module, config: DriveConfig) -> torch.optim.Optimizer:
    params = [p for p in model.parameters() if p.requires_grad]
    o = config.optim
    if o.name == "sgd":
        return torch.optim.SGD(params, lr=o.lr, momentum=o.momentum, weight_decay=o.weight_decay)
    return torch.optim.Adam(params, lr=o.lr, weight_decay=o.weight_decay)


def own_share(exposure: ExposureConfig, step: int, steps: int) -> float:
    """Scheduled sampling: the probability of feeding back the model's own output at ``step``
    (1..steps), linear from ``own_start`` to ``own_end``."""
    a, b = exposure.own_start, exposure.own_end
    return a + (b - a) * (step - 1) / max(1, steps - 1)


def make_loss_at(device: torch.device, kind: str = "mse",
                 exposure: ExposureConfig | None = None, steps: int = 1, seed: int = 0,
                 huber_delta: float = 0.1):
    """``loss_at(model, batch)`` for ``core.trainer.fit``: eq. 5.1 (or L1 / Huber) on one
    N x M batch; for GT feedback, ``exposure`` mixes in own outputs and noise."""
    exposure = exposure or ExposureConfig()

    def loss_at(model: SteeringModel, batch: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        frames = frames_to_tensor(batch["frames"]).to(device)
        steering = torch.as_tensor(batch["steering"], dtype=torch.float32, device=device)
        throttle = torch.as_tensor(batch["throttle"], dtype=torch.float32, device=device)
        mask = torch.as_tensor(batch["throttle_mask"], dtype=torch.float32, device=device)
        steer_mask = None
        if "steering_mask" in batch and not np.all(batch["steering_mask"]):
            steer_mask = torch.as_tensor(batch["steering_mask"], dtype=torch.float32,
                                         device=device)
        fed_steering, own = steering, None
        if model.feedback == "gt" and (exposure.own_end or exposure.own_start or
                                       exposure.noise):
            # Its own stream (2): the data of the step (stream 0) stays as it was.
            step = int(batch.get("step", 1))
            rng = step_rng(seed, step, stream=2)
            own = torch.as_tensor(rng.random(steering.shape)
                                  < own_share(exposure, step, steps), device=device)
            if exposure.noise:
                fed_steering = steering + torch.as_tensor(
                    rng.normal(0.0, exposure.noise, steering.shape), dtype=torch.float32,
                    device=device)
        # Teacher commands for GT feedback: unknown labels are NaN, so the model feeds back
        # its own output there.
        teacher = torch.stack([fed_steering, torch.where(mask > 0, throttle, torch.nan)], -1)
        return steering_loss(model(frames, teacher, own=own), steering, throttle, mask, kind,
                             steer_mask, huber_delta)

    return loss_at


def load_data(config: DriveConfig) -> tuple[DrivingLog, DrivingLog, DrivingLog]:
    if not config.data:
        raise ConfigError("no data: pass --data LOG.csv (or a folder holding driving_log.csv)")
    log = read_steering_log(config.data, skip_missing=config.skip_missing)
    return time_split(log, config.val, config.test)


def train(config: DriveConfig, run_dir: str | Path, resume: bool = False,
          progress: bool = True) -> TrainResult:
    """Train on the first block of the log, validate on the next, test on the last."""
    config = resolve_config(config)
    run_dir = Path(run_dir)
    if resume:
        check_resume(run_dir, config_to_dict(config))
    train_log, val_log, test_log = load_data(config)
    return train_on(config, run_dir, train_log, val_log, test_log, resume=resume,
                    progress=progress)


def label_notes(log: DrivingLog, smooth_s: float) -> list[str]:
    """What the user should know about the training labels (keyboard data, smoothing)."""
    keyboard, zeros = looks_keyboard_driven(log.steering)
    if not keyboard:
        return []
    if smooth_s:
        return [f"keyboard-driven labels ({zeros:.0%} exact zeros): training on labels "
                f"smoothed over {smooth_s:g} s"]
    return [f"keyboard-driven labels ({zeros:.0%} exact zeros): the MAE-optimal steering is "
            "mostly exactly 0; --smooth-steering SECONDS trains on smoothed labels instead"]


def train_on(config: DriveConfig, run_dir: str | Path, train_log: DrivingLog,
             val_log: DrivingLog, test_log: DrivingLog, test_rows: np.ndarray | None = None,
             store: FrameStore | None = None, resume: bool = False,
             progress: bool = True) -> TrainResult:
    """Train on ``train_log``; best.pt by ``val_log`` (if any rows); score ``test_rows`` of
    ``test_log`` (all rows by default) next to the baselines on the same rows."""
    bound_heap()
    config = resolve_config(config)
    run_dir = Path(run_dir)
    device = resolve_device(config.device)
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    seed_everything(config.seed)
    model = build_model(config.model)
    if model.arch != "base" and config.sequences.frames < 2:
        raise RoadsightError("sequences.frames must be >= 2 for a recurrent model")
    store = store or FrameStore(config.sequences.frame_size, config.sequences.cache)
    notes = label_notes(train_log, config.smooth_steering)
    train_median = float(np.nanmedian(train_log.steering))
    fit_log = smooth_steering(train_log, config.smooth_steering) if config.smooth_steering \
        else train_log
    data = SteeringSequences(fit_log, config.sequences, config.seed, store)

    evaluate = None
    if len(val_log):
        def evaluate(m: SteeringModel) -> dict[str, float]:
            result = evaluate_open_loop(m, val_log, store)
            return {"val_steering_mae": result.steering.mae,
                    "val_steering_std": result.steering.std,
                    "val_steering_rmse": result.steering.rmse}
    else:
        notes.append("no validation rows: only checkpoints/last.pt is written (best.pt "
                     "needs --val > 0)")
        stale = run_dir / "checkpoints" / "best.pt"
        if stale.exists() and not resume:
            stale.unlink()  # a best.pt of an earlier run here would no longer be this run's

    loss_at = make_loss_at(device, config.loss, config.exposure, config.loop.steps,
                           config.seed, config.huber_delta)
    result = fit(task=TASK, run_dir=run_dir, model=model, optimizer=make_optimizer(model, config),
                 config=config_to_dict(config), loop=config.loop, batch_at=data.batch_at,
                 loss_at=loss_at, evaluate=evaluate,
                 best_key="val_steering_mae" if evaluate else None, best_mode="min",
                 resume=resume, device=device, progress=progress)
    if not is_main_process():  # under torchrun rank 0 alone writes the run's plots and tests
        return TrainResult(run_dir=run_dir, fit=result, test=None, model=model)
    atomic_write_text(run_dir / "train_stats.json", json.dumps(
        {"train_median": train_median, "train_rows": len(train_log)}, indent=2) + "\n")
    # Fig. 5.9: the labels as recorded and as the model sees them after augmentation.
    augmented = np.concatenate([data.steering_at(s).ravel() for s in range(1, 501)])
    recorded = train_log.steering[np.isfinite(train_log.steering)]
    plot_steering_histograms(run_dir / "steering_histogram.png", recorded,
                             augmented[np.isfinite(augmented)], train_log.steering_unit)
    test = None
    if len(test_log):
        test = evaluate_open_loop(model, test_log, store, progress, test_rows, train_median)
        atomic_write_text(run_dir / "test.json", json.dumps(test.to_json_dict(), indent=2) + "\n")
        plot_steering_over_time(run_dir / "test_steering.png", test,
                                title=f"{config.model.arch} {config.model.feedback or ''}")
    return TrainResult(run_dir=run_dir, fit=result, test=test, model=model,
                       train_median=train_median, notes=tuple(notes))
