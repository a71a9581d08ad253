"""The resolved configuration of one steering run (saved in ``config.yaml`` and checkpoints)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from roadsight.core.trainer import LoopConfig
from roadsight.datasets.steering import SequenceConfig
from roadsight.drive.models import ModelConfig

# The default preset of `drive train` / `drive compare` (the recipe for simulator recordings).
SIM_PRESET = Path(__file__).resolve().parents[1] / "configs" / "drive" / "sim.yaml"


@dataclass
class OptimConfig:
    """Mini-batch SGD (section 5.3) or Adam (the default: faster on a CPU budget)."""

    name: str = "adam"  # "adam" or "sgd"
    lr: float = 1e-3
    momentum: float = 0.9  # sgd only
    weight_decay: float = 0.0


@dataclass
class ExposureConfig:
    """Exposure-bias cure for GT-feedback models (they drive on their own outputs).

    Scheduled sampling: at training step s of S, each fed-back command is the model's own
    output with probability ``own_start + (own_end - own_start) * (s - 1) / (S - 1)``, else
    the ground truth plus Gaussian ``noise`` (std, steering units). PRE models always feed
    back their own output and ignore this.
    """

    own_start: float = 0.0
    own_end: float = 0.0
    noise: float = 0.0


@dataclass
class DriveConfig:
    """Everything that decides a steering run; defaults train a good simulator model."""

    seed: int = 0
    data: str = ""  # driving_log.csv, interpolated.csv, or a folder holding one
    skip_missing: bool = False
    val: float = 0.0  # fraction of rows (time-ordered, before the test block) for validation
    test: float = 0.2  # last fraction of rows, held out
    device: str = "cpu"
    threads: int | None = None  # torch CPU threads (None: torch's default)
    loss: str = "mse"  # "mse" = eq. 5.1; "l1" = absolute errors (what MAE rewards); "huber"
    huber_delta: float = 0.1  # loss "huber" only: squared below, absolute above
    smooth_steering: float = 0.0  # seconds: train on labels averaged over this window (0: off)
    exposure: ExposureConfig = dataclasses.field(default_factory=ExposureConfig)
    sequences: SequenceConfig = dataclasses.field(default_factory=SequenceConfig)
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)
    optim: OptimConfig = dataclasses.field(default_factory=OptimConfig)
    loop: LoopConfig = dataclasses.field(
        default_factory=lambda: LoopConfig(steps=3000, log_every=50, checkpoint_every=500))


def check_drive_config(config: DriveConfig) -> DriveConfig:
    """Refuse counts, sizes and rates that would fail deep inside numpy or torch (or train
    nothing), before the log is read: one ``ConfigError`` naming the key."""
    from roadsight.core.errors import ConfigError

    s, o = config.sequences, config.optim
    if len(s.frame_size) != 2 or min(s.frame_size) < 8:
        raise ConfigError(f"sequences.frame_size: {list(s.frame_size)} is not [height, width] "
                          "of at least 8 pixels each")
    for key, value, ok in (("sequences.sequences", s.sequences, s.sequences >= 1),
                           ("sequences.frames", s.frames, s.frames >= 1),
                           ("optim.lr", o.lr, o.lr > 0),
                           ("optim.weight_decay", o.weight_decay, o.weight_decay >= 0)):
        if not ok:
            raise ConfigError(f"{key}: {value!r} is out of range")
    return config
