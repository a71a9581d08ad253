"""Temporal-detector training configuration (phase 3 of the document: detector frozen).

Defaults: clips of 8 frames (LSTM-SSD unrolls 4-10), Adam at 3e-4 with a cosine decay on the
temporal part only, batch 4 clips, 600 steps (a few CPU minutes with cached candidates),
train / validation sequences named by seqmap split files
(``ROOT/evaluate_tracking.seqmap.<split>``, with TrackEval's split names training_minus_val
and val, which the synthetic world writes). Presets in ``configs/video/*.yaml`` only state
what differs (the variant).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from roadsight.core.config import load_config
from roadsight.core.errors import ConfigError
from roadsight.core.trainer import LoopConfig
from roadsight.datasets.transforms import AugmentConfig
from roadsight.video.loss import SlotLoss
from roadsight.video.model import VideoModelConfig

# Inside the package, so an installed wheel has its presets (the repository's top-level
# ``configs`` is a link to this folder).
PRESET_DIR = Path(__file__).resolve().parents[1] / "configs" / "video"


@dataclass
class VideoDataConfig:
    """Which sequences (seqmap split names) and how clips are cut and augmented."""

    train_split: str = "training_minus_val"
    val_split: str = "val"
    clip_length: int = 8
    # Detector outputs computed once per frame and view (video.cache): view 0 plain, views
    # 1.. each one fixed ``augment`` transform; every clip reads all its frames in one view.
    cache_candidates: bool = True
    cached_views: int = 4
    cache_mb: int = 1024
    augment: AugmentConfig = field(default_factory=AugmentConfig)


@dataclass
class VideoOptimConfig:
    """Adam on the temporal parameters (the detector is frozen), lr decayed by a cosine.

    Measured on the synthetic tracking world (6 training sequences): at a constant 1e-3 with
    batches of 2 clips the val mAP swung by ±3 from one evaluation to the next and the F
    variants, which read 768-channel features, overfit the few training sequences within
    a thousand steps. 3e-4, 4 clips a batch and a cosine to 0 at the last step give a final
    model that is stable (the last checkpoint is the one to use, no pick of the best on val).
    """

    lr: float = 3e-4
    weight_decay: float = 0.0
    batch_size: int = 4
    schedule: Literal["constant", "cosine"] = "cosine"


@dataclass
class VideoConfig:
    """A full temporal training run; saved with every checkpoint (plus the detector's config)."""

    model: VideoModelConfig = field(default_factory=VideoModelConfig)
    loss: SlotLoss = field(default_factory=SlotLoss)
    data: VideoDataConfig = field(default_factory=VideoDataConfig)
    optim: VideoOptimConfig = field(default_factory=VideoOptimConfig)
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(
        steps=600, log_every=10, checkpoint_every=100, eval_every=0, grad_clip=10.0))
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
