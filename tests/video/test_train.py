"""Clips, training through core.trainer, the val table and predict files, on a tiny world."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch
from click.testing import CliRunner

from roadsight.cli.main import main_group
from roadsight.core.checkpoint import load_checkpoint, load_model
from roadsight.datasets.clips import ClipBatches, TrackingClips
from roadsight.datasets.transforms import AugmentConfig
from roadsight.formats.kitti_tracking import read_tracking_results
from roadsight.video.cache import CachedClipBatches, CandidateCache
from roadsight.video.config import VideoConfig
from roadsight.video.loss import SlotLoss
from roadsight.video.model import TemporalDetector, VideoModelConfig
from roadsight.video.train import clip_loss, load_frozen_detector, lr_factor


def test_clips_share_one_augmentation_and_are_pure_in_the_step(tiny_tracking: Path) -> None:
    clips = TrackingClips(tiny_tracking, ["0000"], ["Car"], [128, 64], clip_length=3)
    assert len(clips) == 4   # starts 0..3 of a 6-frame sequence
    augment = AugmentConfig(flip=True, scale=[0.8, 1.2], translate=0.1)
    batches = ClipBatches(clips, batch_size=2, seed=5, augment_config=augment)
    images, targets = batches(3)
    again, _ = batches(3)
    torch.testing.assert_close(images, again)
    assert images.shape == (2, 3, 3, 64, 128)
    # the two cars move 8 px per frame (scaled to the input): the same augmentation across
    # the clip keeps that motion constant instead of jittering it
    for clip in targets:
        widths = [float(t["boxes"][0, 2] - t["boxes"][0, 0]) for t in clip]
        assert max(widths) - min(widths) < 0.5
        steps = [abs(float(clip[t + 1]["boxes"][0, 0] - clip[t]["boxes"][0, 0]))
                 for t in range(2)]
        assert abs(steps[0] - steps[1]) < 0.5


def test_cached_observations_give_the_same_loss_as_running_the_detector(
        tiny_tracking: Path, tiny_detector_checkpoint: Path) -> None:
    torch.manual_seed(0)
    detector, _ = load_frozen_detector(tiny_detector_checkpoint)
    model = TemporalDetector(detector, VideoModelConfig(variant="FD", top_k=16, hidden=16,
                                                        feature_dim=8))
    torch.nn.init.normal_(model.refiner.score_head.weight, std=0.3)
    clips = TrackingClips(tiny_tracking, ["0000"], ["Car", "Pedestrian"], [128, 64], 3)
    cached = CachedClipBatches(CandidateCache(model, clips, progress=False), 2, seed=1)
    direct = ClipBatches(clips, 2, seed=1, augment_config=None)
    assert cached.indices(4) == direct.indices(4)
    a = clip_loss(model, cached(4), SlotLoss(), "cpu")
    b = clip_loss(model, direct(4), SlotLoss(), "cpu")
    torch.testing.assert_close(a["loss"], b["loss"], rtol=2e-3, atol=1e-4)  # float16 features


def test_cached_views_hold_one_augmentation_per_clip_in_maps_and_boxes(
        tiny_tracking: Path, tiny_detector_checkpoint: Path) -> None:
    from roadsight.video.cache import view_seed

    detector, _ = load_frozen_detector(tiny_detector_checkpoint)
    model = TemporalDetector(detector, VideoModelConfig(variant="FD", top_k=16, hidden=16,
                                                        feature_dim=8))
    clips = TrackingClips(tiny_tracking, ["0000"], ["Car", "Pedestrian"], [128, 64], 3)
    augment = AugmentConfig(flip=True, scale=[0.8, 1.2], translate=0.1)
    cache = CandidateCache(model, clips, progress=False, views=3, augment=augment, seed=7)
    for view in range(3):
        steps, targets = cache.batch([1], views=[view])
        # the cache holds what the detector sees on the clip augmented with the view's seed:
        # its maps and candidate boxes, and the same transform's ground truth, frame by frame
        images, direct_targets = clips.clip(1, view_seed(7, view), augment if view else None)
        with torch.no_grad():
            for t in range(3):
                seen = model.observe(images[t:t + 1])
                torch.testing.assert_close(steps[t].features, seen.features, rtol=1e-2,
                                           atol=1e-2)  # stored as float16
                torch.testing.assert_close(steps[t].boxes, seen.boxes)
                torch.testing.assert_close(targets[0][t]["boxes"], direct_targets[t]["boxes"])
        # one transform for the whole clip: the car's width stays put frame to frame
        widths = [float(t["boxes"][0, 2] - t["boxes"][0, 0]) for t in targets[0]]
        assert max(widths) - min(widths) < 0.5
    plain = cache.batch([1], views=[0])[1][0][0]["boxes"]
    assert not torch.allclose(cache.batch([1], views=[1])[1][0][0]["boxes"], plain)
    batches = CachedClipBatches(cache, 2, seed=1)
    assert batches.views(5) == batches.views(5)  # pure in the step: exact resume holds
    assert {v for step in range(1, 30) for v in batches.views(step)} == {0, 1, 2}


def test_more_than_one_cached_view_needs_an_augmentation(tiny_tracking: Path,
                                                         tiny_detector_checkpoint: Path) -> None:
    import pytest

    from roadsight.core.errors import RoadsightError

    detector, _ = load_frozen_detector(tiny_detector_checkpoint)
    model = TemporalDetector(detector, VideoModelConfig(variant="D", top_k=16, hidden=16))
    clips = TrackingClips(tiny_tracking, ["0000"], ["Car"], [128, 64], 3)
    with pytest.raises(RoadsightError, match=r"needs data\.augment"):
        CandidateCache(model, clips, progress=False, views=2, augment=None)


def test_convlstm_trains_through_the_frozen_head(tiny_tracking: Path,
                                                 tiny_detector_checkpoint: Path) -> None:
    detector, _ = load_frozen_detector(tiny_detector_checkpoint)
    model = TemporalDetector(detector, VideoModelConfig(variant="convlstm", conv_hidden=8,
                                                        conv_bottleneck=8))
    clips = TrackingClips(tiny_tracking, ["0000"], ["Car", "Pedestrian"], [128, 64], 2)
    batches = ClipBatches(clips, 1, seed=0, augment_config=None)
    losses = clip_loss(model.train(), batches(1), SlotLoss(), "cpu")
    assert {"loss", "loss_cls", "loss_box"} <= set(losses)
    losses["loss"].backward()
    assert model.convlstm.project.weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in model.detector.parameters())


def _train(tmp_path: Path, detector: Path, data: Path, preset: str, name: str,
           *extra: str):
    args = ["video", "train", "--detector", str(detector), "--data", str(data), "--config",
            preset, "--steps", "2", "--device", "cpu", "--out", str(tmp_path / name),
            "data.clip_length=2", "optim.batch_size=1", "loop.eval_every=0",
            "model.top_k=16", "model.hidden=16", "model.feature_dim=8", "model.conv_hidden=8",
            "model.conv_bottleneck=8", *extra]
    return CliRunner().invoke(main_group, args)


def test_train_val_predict(tmp_path: Path, tiny_detector_checkpoint: Path,
                           tiny_tracking: Path) -> None:
    # cached detector outputs (the default); the augmented path shares clip_loss, tested above
    run = _train(tmp_path, tiny_detector_checkpoint, tiny_tracking, "fd", "fd")
    assert run.exit_code == 0, run.output
    checkpoint = tmp_path / "fd/checkpoints/last.pt"
    payload = load_checkpoint(checkpoint, task="video")
    assert payload["step"] == 2 and payload["config"]["model"]["variant"] == "FD"
    assert "map_r40" in payload["metrics"] and "fps" in payload["metrics"]
    # the detector is frozen: its weights in the video checkpoint equal the original's
    original = load_checkpoint(tiny_detector_checkpoint, task="detect")["model"]
    for key, value in original.items():
        torch.testing.assert_close(payload["model"][f"detector.{key}"], value)
    assert load_model(checkpoint).config.variant == "FD"

    val = CliRunner().invoke(main_group, [
        "video", "val", "--detector", str(tiny_detector_checkpoint), "--model", str(checkpoint),
        "--data", str(tiny_tracking)])
    assert val.exit_code == 0, val.output
    assert "Person_sitting" in val.output   # the conversion note is printed
    names = {"Base", "FD"}
    rows = [line.split()[0] for line in val.output.splitlines()
            if line.split() and line.split()[0] in names]
    assert rows == ["Base", "FD"]
    assert "mAP" in val.output and "FPS" in val.output

    out = tmp_path / "det"
    predict = CliRunner().invoke(main_group, ["video", "predict", "--model", str(checkpoint),
                                              "--data", str(tiny_tracking), "--out", str(out)])
    assert predict.exit_code == 0, predict.output
    detections = read_tracking_results(out / "0001.txt", n_frames=6)
    assert (detections.track_id == -1).all()


def test_base_cannot_be_trained(tmp_path: Path, tiny_detector_checkpoint: Path,
                                tiny_tracking: Path) -> None:
    run = _train(tmp_path, tiny_detector_checkpoint, tiny_tracking, "base", "base")
    assert run.exit_code != 0
    assert "nothing to train" in str(run.exception) + run.output


def test_table_marks_a_class_a_model_never_detected() -> None:
    from types import SimpleNamespace

    from roadsight.video.evaluate import table_rows

    def result(classes: list[str], value: float):
        cell = SimpleNamespace(ap_r40=value)
        return SimpleNamespace(classes={c: {"easy": cell, "moderate": cell, "hard": cell}
                                        for c in classes}, map_r40=value)

    text = table_rows({"Base": (result(["Car", "Pedestrian"], 50.0), 10.0),
                       "D": (result(["Car"], 60.0), 9.0)})
    lines = text.splitlines()
    assert "Pedestrian" in lines[0]
    assert lines[3].split() == ["D", "60.00", "60.00", "60.00", "-", "-", "-", "60.00", "9.0"]


def test_cosine_schedule_decays_from_the_base_lr_to_zero_at_the_last_step() -> None:
    config = VideoConfig()
    config = dataclasses.replace(config, loop=dataclasses.replace(config.loop, steps=100))
    factor = lr_factor(config)
    assert factor(0) == 1.0
    assert abs(factor(50) - 0.5) < 1e-9
    assert factor(100) == 0.0 and factor(150) == 0.0
    constant = dataclasses.replace(config, optim=dataclasses.replace(config.optim,
                                                                     schedule="constant"))
    assert lr_factor(constant)(100) == 1.0
