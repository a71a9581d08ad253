"""Temporal-detector training configuration (phase 3 of the document: detector frozen).

Defaults: clips of 8 frames (LSTM-SSD unrolls 4-10), Adam at 1e-3 on the temporal part only,
batch 2 clips, train / validation sequences named by seqmap split files
(``ROOT/evaluate_tracking.seqmap.<split>``, with TrackEval's split names training_minus_val
and val, which the synthetic world writes). Presets in ``configs/video/*.yaml`` only state
what differs (the variant).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from roadsight.core.config import load_config
from roadsight.core.errors import ConfigError
from roadsight.core.trainer import LoopConfig
from roadsight.datasets.transforms import AugmentConfig
from roadsight.video.loss import SlotLoss
from roadsight.video.model import VideoModelConfig

PRESET_DIR = Path(__file__).resolve().parents[3] / "configs" / "video"


@dataclass
class VideoDataConfig:
    """Which sequences (seqmap split names) and how clips are cut and augmented."""

    train_split: str = "training_minus_val"
    val_split: str = "val"
    clip_length: int = 8
    cache_candidates: bool = True   # detector outputs computed once (then no augmentation)
    cache_mb: int = 1024
    augment: AugmentConfig = field(default_factory=AugmentConfig)


@dataclass
class VideoOptimConfig:
    """Adam on the temporal parameters; the detector is frozen."""

    lr: float = 1e-3
    weight_decay: float = 0.0
    batch_size: int = 2


@dataclass
class VideoConfig:
    """A full temporal training run; saved with every checkpoint (plus the detector's config)."""

    model: VideoModelConfig = field(default_factory=VideoModelConfig)
    loss: SlotLoss = field(default_factory=SlotLoss)
    data: VideoDataConfig = field(default_factory=VideoDataConfig)
    optim: VideoOptimConfig = field(default_factory=VideoOptimConfig)
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(
        steps=3000, log_every=10, checkpoint_every=500, eval_every=1000, grad_clip=10.0))
    seed: int = 0


def load_video_config(name: str | Path) -> VideoConfig:
    """A preset name (``fd`` -> ``configs/video/fd.yaml``) or a YAML path."""
    path = Path(name)
    if path.suffix not in (".yaml", ".yml"):
        path = PRESET_DIR / f"{name}.yaml"
        if not path.exists():
            known = sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))
            raise ConfigError(f"no video preset {name!r}; presets: {', '.join(known)}")
    elif not path.exists():
        raise ConfigError(f"{path}: config file not found")
    return load_config(VideoConfig, path)
