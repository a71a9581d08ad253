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
from roadsight.core.seeding import seed_everything
from roadsight.core.trainer import FitResult, fit
from roadsight.datasets.steering import FrameStore, SteeringSequences, time_split
from roadsight.drive.config import DriveConfig, check_drive_config
from roadsight.drive.evaluate import OpenLoopResult, evaluate_open_loop
from roadsight.drive.models import (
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


def resolve_config(config: DriveConfig) -> DriveConfig:
    """Make the config self-consistent before it is saved (the saved one rebuilds the model)."""
    check_drive_config(config)
    model = check_model_config(dataclasses.replace(
        config.model, frame_size=tuple(config.sequences.frame_size)))
    if model.backbone.name == "vgg16" and model.backbone.weights is None:
        raise ConfigError("the vgg16 backbone is frozen: without pretrained weights it "
                          "learns nothing; pass --weights PATH (a torchvision vgg16 state "
                          "dict) or --weights imagenet")
    if config.loss not in ("mse", "l1"):
        raise ConfigError(f"loss: {config.loss!r} is not 'mse' (eq. 5.1) or 'l1'")
    if config.optim.name not in ("adam", "sgd"):
        raise ConfigError(f"optim.name: {config.optim.name!r} is not 'adam' or 'sgd'")
    return dataclasses.replace(config, model=model)


def make_optimizer(model: torch.nn.Module, config: DriveConfig) -> torch.optim.Optimizer:
    params = [p for p in model.parameters() if p.requires_grad]
    o = config.optim
    if o.name == "sgd":
        return torch.optim.SGD(params, lr=o.lr, momentum=o.momentum, weight_decay=o.weight_decay)
    return torch.optim.Adam(params, lr=o.lr, weight_decay=o.weight_decay)


def make_loss_at(device: torch.device, kind: str = "mse"):
    """``loss_at(model, batch)`` for ``core.trainer.fit``: eq. 5.1 on one N x M batch."""

    def loss_at(model: SteeringModel, batch: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        frames = frames_to_tensor(batch["frames"]).to(device)
        steering = torch.as_tensor(batch["steering"], dtype=torch.float32, device=device)
        throttle = torch.as_tensor(batch["throttle"], dtype=torch.float32, device=device)
        mask = torch.as_tensor(batch["throttle_mask"], dtype=torch.float32, device=device)
        # Teacher commands for GT feedback: unknown throttle is NaN, so the model feeds back
        # its own throttle there.
        teacher = torch.stack([steering, torch.where(mask > 0, throttle, torch.nan)], -1)
        return steering_loss(model(frames, teacher), steering, throttle, mask, kind)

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
    device = resolve_device(config.device)
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    seed_everything(config.seed)
    model = build_model(config.model)
    store = FrameStore(config.sequences.frame_size, config.sequences.cache)
    data = SteeringSequences(train_log, config.sequences, config.seed, store)
    if model.arch != "base" and config.sequences.frames < 2:
        raise RoadsightError("sequences.frames must be >= 2 for a recurrent model")

    evaluate = None
    if len(val_log):
        def evaluate(m: SteeringModel) -> dict[str, float]:
            result = evaluate_open_loop(m, val_log, store)
            return {"val_steering_mae": result.steering.mae,
                    "val_steering_std": result.steering.std,
                    "val_steering_rmse": result.steering.rmse}

    result = fit(task=TASK, run_dir=run_dir, model=model, optimizer=make_optimizer(model, config),
                 config=config_to_dict(config), loop=config.loop, batch_at=data.batch_at,
                 loss_at=make_loss_at(device, config.loss), evaluate=evaluate,
                 best_key="val_steering_mae" if evaluate else None, best_mode="min",
                 resume=resume, device=device, progress=progress)
    if not is_main_process():  # under torchrun rank 0 alone writes the run's plots and tests
        return TrainResult(run_dir=run_dir, fit=result, test=None, model=model)
    # Fig. 5.9: the labels as recorded and as the model sees them after augmentation.
    augmented = np.concatenate([data.steering_at(s).ravel() for s in range(1, 501)])
    plot_steering_histograms(run_dir / "steering_histogram.png", train_log.steering, augmented,
                             train_log.steering_unit)
    test = None
    if len(test_log):
        test = evaluate_open_loop(model, test_log, store, progress)
        atomic_write_text(run_dir / "test.json", json.dumps(test.to_json_dict(), indent=2) + "\n")
        plot_steering_over_time(run_dir / "test_steering.png", test,
                                title=f"{config.model.arch} {config.model.feedback or ''}")
    return TrainResult(run_dir=run_dir, fit=result, test=test, model=model)
