"""Detector and training configuration: small dataclasses whose defaults are the document's.

The document's recipe (ch. 3): ImageNet backbone, SGD momentum 0.9, batch 20, lr 0.01 halved
every 10k steps, 50k steps; SqueezeDet's 1248×384 input, 9 k-means anchors, top-64 boxes and
per-class NMS at IoU 0.4. Presets in ``configs/detect/*.yaml`` only state what differs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from roadsight.core.config import load_config
from roadsight.core.errors import ConfigError
from roadsight.core.trainer import LoopConfig
from roadsight.datasets.transforms import AugmentConfig
from roadsight.detect.anchors import SQUEEZEDET_ANCHORS
from roadsight.detect.loss import DetectionLoss
from roadsight.detect.matcher import Matcher
from roadsight.detect.postprocess import Postprocess

# Inside the package, so an installed wheel has its presets (the repository's top-level
# ``configs`` is a link to this folder).
PRESET_DIR = Path(__file__).resolve().parents[1] / "configs" / "detect"


@dataclass
class BackboneConfig:
    """Which trunk, which taps, which starting weights (see ``detect.backbones``)."""

    name: str = "squeezenet_v1"
    taps: list[str] = field(default_factory=lambda: ["fire11"])
    weights: str | None = "imagenet"
    batch_norm: bool = False
    wide: bool = False


@dataclass
class ModelConfig:
    """Everything ``build_from_config`` needs to rebuild the network.

    ``input_size`` is (width, height) of the network input; ``anchors`` are (w, h) in those
    pixels, or None to run k-means (``anchors_k`` shapes) on the training labels at train time.
    ``coder_weights`` scale eq. 3.1's offsets (1, 1, 1, 1 is eq. 3.1 verbatim).
    ``anchor_densify`` > 1 repeats every anchor narrower (lower) than its map's stride at that
    many positions across each cell (``detect.anchors.densify_shapes``), so thin pedestrians
    get anchors that overlap them. ``fpn_channels`` > 0 fuses the taps top-down (FPN,
    ``detect.neck``) into that many channels each before the head; 0: the taps go straight in.
    """

    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    classes: list[str] = field(default_factory=lambda: ["Car", "Pedestrian", "Cyclist"])
    input_size: list[int] = field(default_factory=lambda: [1248, 384])
    anchors: list[list[float]] | None = field(
        default_factory=lambda: [list(map(float, a)) for a in SQUEEZEDET_ANCHORS])
    anchors_k: int = 9
    anchor_densify: int = 1
    fpn_channels: int = 0
    head_dropout: float = 0.0
    coder_weights: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0, 1.0])
    matcher: Matcher = field(default_factory=Matcher)
    loss: DetectionLoss = field(default_factory=DetectionLoss)
    postprocess: Postprocess = field(default_factory=Postprocess)


@dataclass
class SyntheticData:
    """Synthetic frames a preset trains on besides the user's ``--data`` roots.

    Rendered once by ``roadsight data synth object`` rules into a cache folder keyed on every
    field that changes the pixels (``detect.synthetic_cache``); ``share`` is the synthetic
    root's share of every batch, the rest goes to the ``--data`` roots. ``pretrain_steps`` > 0
    first trains the same model on these frames alone for that many steps (cached too, keyed
    on its whole config, so runs on other real roots share it) and starts from it, as
    ``--init`` would (``detect.pretrain``). ``anchors_from`` (with ``model.anchors: null``):
    ``all`` runs k-means on the labels of every root the (pre)training draws from, so a
    pretraining's anchors are the synthetic world's; ``data`` runs it on the ``--data`` roots'
    labels alone, before the pretraining, which then learns those anchors. Why ``data``: the
    anchors should describe the camera the model is for, and the synthetic world's boxes are
    larger than real KITTI's (median height 31 vs 20 px at 512x160; k-means anchors of one real
    root cover the other's boxes at mean best IoU 0.70, the synthetic ones at 0.61-0.64).
    Better coverage did not mean a better detector in the one measurement so far
    (``kitti-fewshot-cpu``, seed 0, one fold of ``detect cv`` on the 40 real frames: the
    held-out root's Car Moderate 11.51 with ``data``, 17.77 with ``all``), so the preset keeps
    ``all``; with other cameras it is worth measuring.
    """

    frames: int = 300
    seed: int = 0
    randomize: int = 0  # domain randomisation level 0..3 (synth.randomize)
    car_look: str = "plain"  # plain or detailed cars (synth.car_look)
    width: int = 624
    height: int = 188
    share: float = 0.5
    pretrain_steps: int = 0
    anchors_from: Literal["all", "data"] = "all"
    # > 1: pretrain this many times (seeds seed, seed + 1, ...; each its own k-means anchors)
    # and start from the one that scores best on the synthetic val frames (detect.pretrain).
    pretrain_candidates: int = 1


@dataclass
class DataConfig:
    """Which frames to train and validate on, and what counts as a trainable box.

    ``mix``: share of each ``--data`` root in every batch (equal when None); ``synthetic``:
    synthetic frames rendered into a cache on first use and mixed in (None: none).
    """

    synthetic: SyntheticData | None = None
    mix: list[float] | None = None
    train_split: str = "train"
    val_split: str = "val"
    val_max_frames: int = 0  # 0: every validation frame in periodic evaluation
    min_height: float = 0.0  # ground truth lower than this (px, network input) is ignored
    cache_mb: int = 2048
    augment: AugmentConfig = field(default_factory=AugmentConfig)


@dataclass
class OptimConfig:
    """The optimizer and its lr schedule.

    The document's: SGD with momentum, lr multiplied by ``lr_gamma`` every ``lr_step`` steps.
    ``name: adamw`` (``momentum`` is then Adam's beta1) and ``schedule: cosine`` (from ``lr``
    after the warm-up down to 0 at the last step) are for short from-scratch budgets, where
    a step schedule never gets to lower the lr.
    """

    name: Literal["sgd", "adamw"] = "sgd"
    schedule: Literal["step", "cosine"] = "step"
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 1e-4
    batch_size: int = 20
    lr_step: int = 10000
    lr_gamma: float = 0.5
    warmup_steps: int = 0


@dataclass
class DetectConfig:
    """A full training run: model, data, optimizer, loop; saved with every checkpoint."""

    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(
        steps=50000, log_every=10, checkpoint_every=1000, eval_every=5000))
    seed: int = 0


def preset_path(name: str | Path) -> Path:
    """``squeezenet-v1`` -> ``configs/detect/squeezenet-v1.yaml``; a path is taken as is."""
    path = Path(name)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.exists():
            raise ConfigError(f"{path}: config file not found")
        return path
    for folder in (Path.cwd() / "configs" / "detect", PRESET_DIR):
        candidate = folder / f"{name}.yaml"
        if candidate.exists():
            return candidate
    known = sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))
    raise ConfigError(f"no detector preset {name!r}; presets: {', '.join(known)}")


def load_detect_config(name: str | Path) -> DetectConfig:
    """Load a preset by name or a YAML path into a :class:`DetectConfig`."""
    return load_config(DetectConfig, preset_path(name))


def check_detect_config(config: DetectConfig) -> DetectConfig:
    """Refuse values that would crash deep inside torch or train a meaningless model, before
    any data is read: each problem is a one-line ``ConfigError`` naming the key."""
    from roadsight.metrics.kitti_object_rules import EVALUATED_CLASSES

    m, o, p = config.model, config.optim, config.model.postprocess
    if len(m.input_size) != 2 or min(m.input_size) < 32:
        raise ConfigError(f"model.input_size: {m.input_size} is not [width, height] of at "
                          "least 32 pixels each")
    if not m.classes or len(set(m.classes)) != len(m.classes):
        raise ConfigError(f"model.classes: {m.classes} must name one or more distinct classes")
    unknown = [c for c in m.classes if c not in EVALUATED_CLASSES]
    if unknown:
        raise ConfigError(f"model.classes: {unknown} not among the classes the KITTI 2D "
                          f"protocol evaluates ({', '.join(EVALUATED_CLASSES)}, as spelt)")
    if m.anchors is None and m.anchors_k < 1:
        raise ConfigError(f"model.anchors_k: {m.anchors_k}; k-means needs at least 1 anchor")
    if m.anchors is not None and (not m.anchors or any(len(a) != 2 or min(a) <= 0
                                                      for a in m.anchors)):
        raise ConfigError(f"model.anchors: expected [[w, h], ...] with w, h > 0, got "
                          f"{m.anchors}")
    checks = [("optim.batch_size", o.batch_size >= 1), ("optim.lr", o.lr > 0),
              ("optim.lr_step", o.lr_step >= 1), ("optim.lr_gamma", o.lr_gamma > 0),
              ("optim.warmup_steps", o.warmup_steps >= 0),
              ("model.head_dropout", 0 <= m.head_dropout < 1),
              ("model.anchor_densify", m.anchor_densify >= 1),
              ("model.fpn_channels", m.fpn_channels >= 0),
              ("model.postprocess.nms_iou", 0 < p.nms_iou <= 1),
              ("model.postprocess.score_threshold", 0 <= p.score_threshold < 1),
              ("model.postprocess.pre_nms_top_k", p.pre_nms_top_k >= 1),
              ("model.postprocess.max_detections", p.max_detections >= 1),
              ("model.postprocess.box_voting", 0 <= p.box_voting <= 1),
              ("model.postprocess.test_time_scales", bool(p.test_time_scales) and all(
                  round(s * d) >= 32 for s in p.test_time_scales for d in m.input_size)),
              ("model.loss.iou_weight", m.loss.iou_weight >= 0),
              ("data.val_max_frames", config.data.val_max_frames >= 0),
              ("data.min_height", config.data.min_height >= 0),
              ("data.cache_mb", config.data.cache_mb >= 0)]
    spec = config.data.synthetic
    if spec is not None:
        checks.append(("data.synthetic.pretrain_candidates", spec.pretrain_candidates >= 1))
        if spec.pretrain_candidates > 1 and spec.pretrain_steps <= 0:
            raise ConfigError(f"data.synthetic.pretrain_candidates: {spec.pretrain_candidates} "
                              f"pretrainings to choose from, but data.synthetic.pretrain_steps "
                              f"is {spec.pretrain_steps} (no pretraining)")
    for key, ok in checks:
        if not ok:
            section, _, name = key.rpartition(".")
            node = config
            for part in section.split("."):
                node = getattr(node, part)
            raise ConfigError(f"{key}: {getattr(node, name)!r} is out of range")
    return config
