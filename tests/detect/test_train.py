"""Training end to end on a tiny KITTI root: it learns, and resume is exact."""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import torch
from torchvision.ops import box_iou

from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.config import apply_overrides
from roadsight.datasets.detection import DetectionFrames
from roadsight.detect.config import DetectConfig
from roadsight.detect.predictor import TorchPredictor
from roadsight.detect.train import train

NO_AUGMENT = ["data.augment.flip=false", "data.augment.scale=[1,1]", "data.augment.translate=0",
              "data.augment.brightness=0", "data.augment.contrast=0", "data.augment.saturation=0"]


def run_config(model_config, steps: int, *extra: str) -> DetectConfig:
    config = dataclasses.replace(DetectConfig(), model=model_config)
    return apply_overrides(config, [f"loop.steps={steps}", "loop.log_every=1",
                                    "loop.checkpoint_every=2", "loop.eval_every=0",
                                    "optim.batch_size=4", "optim.lr=0.02", *extra])


def test_tiny_detector_overfits_a_few_frames(tiny_kitti, tiny_config, tmp_path) -> None:
    torch.manual_seed(0)
    config = run_config(tiny_config(), 120, *NO_AUGMENT)
    result, _ = train(config, tiny_kitti, tmp_path / "run", progress=False)
    with (tmp_path / "run" / "metrics.csv").open() as handle:
        losses = [float(row["loss"]) for row in csv.DictReader(handle)]
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5])
    assert "map_r40" in result.last_metrics  # the KITTI evaluation ran at the end
    model = torch.load(result.last_path, weights_only=True)  # a plain checkpoint
    assert model["task"] == "detect"
    import roadsight

    predictor = TorchPredictor(roadsight.load(result.last_path))
    frames = DetectionFrames(tiny_kitti, ["Car"], [96, 48], split="all")
    found = total = 0
    for i in range(len(frames)):
        labels = frames.labels(i)
        cars = torch.tensor(labels.bbox[labels.type == "Car"], dtype=torch.float32)
        detection = predictor([frames.image(i)])[0]
        confident = torch.tensor(detection["boxes"][detection["scores"] > 0.2])
        total += len(cars)
        if len(confident):
            found += int((box_iou(cars, confident).max(dim=1).values > 0.5).sum())
    assert found >= 0.75 * total, f"{found} of {total} cars found"


def test_resume_continues_exactly(tiny_kitti, tiny_config, tmp_path) -> None:
    config = run_config(tiny_config(), 4)
    train(config, tiny_kitti, tmp_path / "once", progress=False)
    half = dataclasses.replace(config, loop=dataclasses.replace(config.loop, steps=2))
    train(half, tiny_kitti, tmp_path / "twice", progress=False)
    train(config, tiny_kitti, tmp_path / "twice", resume=True, progress=False)
    once = load_checkpoint(tmp_path / "once" / "checkpoints" / "last.pt")["model"]
    twice = load_checkpoint(tmp_path / "twice" / "checkpoints" / "last.pt")["model"]
    assert once.keys() == twice.keys()
    for key in once:
        assert torch.equal(once[key], twice[key]), key


def test_channels_last_changes_the_layout_not_the_result(tiny_kitti, tiny_config,
                                                        tmp_path) -> None:
    config = run_config(tiny_config(), 2, *NO_AUGMENT)
    nhwc = apply_overrides(config, ["loop.channels_last=true"])
    train(config, tiny_kitti, tmp_path / "nchw", progress=False)
    train(nhwc, tiny_kitti, tmp_path / "nhwc", progress=False)
    fast = load_checkpoint(tmp_path / "nhwc" / "checkpoints" / "last.pt")["model"]
    convs = [k for k, v in fast.items() if v.ndim == 4]
    assert convs and all(fast[k].is_contiguous(memory_format=torch.channels_last)
                         for k in convs)

    def losses(run: str) -> list[float]:
        with (tmp_path / run / "metrics.csv").open() as handle:
            return [float(row["loss"]) for row in csv.DictReader(handle)]

    # Only the summation order differs. Weights are not compared: near-tied negatives swap
    # places in hard-negative mining under rounding, which steers later steps apart.
    assert np.allclose(losses("nchw"), losses("nhwc"), rtol=1e-3)


def test_kmeans_anchors_are_computed_and_saved_when_unset(tiny_kitti, tiny_config,
                                                          tmp_path) -> None:
    config = run_config(tiny_config(anchors="null", anchors_k=2), 1)
    result, resolved = train(config, tiny_kitti, tmp_path / "run", progress=False)
    saved = load_checkpoint(result.last_path)["config"]["model"]["anchors"]
    assert len(saved) == 2 and saved == resolved.model.anchors
    # The shapes come from the cars: 20–32 px wide at the 96×48 input.
    assert all(15 <= w <= 35 for w, _ in saved)


def test_cosine_schedule_warms_up_then_decays_to_zero() -> None:
    from roadsight.detect.train import lr_lambda

    config = apply_overrides(DetectConfig(), ["optim.schedule=cosine", "optim.warmup_steps=10",
                                              "loop.steps=110"])
    factor = lr_lambda(config)
    assert factor(0) == 0.1  # warm-up: (step + 1) / warmup_steps
    assert factor(10) == 1.0
    assert abs(factor(60) - 0.5) < 1e-12
    assert factor(110) < 1e-12
    step = lr_lambda(DetectConfig())  # the document's: halved every 10k steps
    assert step(9999) == 1.0 and step(10000) == 0.5


def test_adamw_decays_weights_but_not_batchnorm_or_biases(tiny_config) -> None:
    from roadsight.detect.model import build_detector
    from roadsight.detect.train import make_optimizer

    model = build_detector(tiny_config())
    config = apply_overrides(DetectConfig(), ["optim.name=adamw", "optim.weight_decay=0.05"])
    optimizer = make_optimizer(config, model)
    assert isinstance(optimizer, torch.optim.AdamW)
    decayed, plain = optimizer.param_groups
    assert decayed["weight_decay"] == 0.05 and plain["weight_decay"] == 0.0
    assert all(p.ndim == 4 for p in decayed["params"])
    assert sum(p.numel() for g in optimizer.param_groups for p in g["params"]) \
        == sum(p.numel() for p in model.parameters())


def test_every_preset_loads_and_the_demo_preset_fits_the_issue() -> None:
    from roadsight.detect.config import PRESET_DIR, load_detect_config

    presets = sorted(PRESET_DIR.glob("*.yaml"))
    assert len(presets) >= 13
    for path in presets:
        load_detect_config(path)  # unknown keys or wrong types raise ConfigError
    demo = load_detect_config("synth-cpu-10m")
    assert demo.model.backbone.name.startswith("squeezenet")
    assert demo.model.input_size[0] >= 624 and demo.model.input_size[1] >= 192
    assert demo.model.backbone.weights is None  # from scratch: nothing to download
