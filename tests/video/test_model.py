"""TemporalDetector on a real (untrained) detector: frozen, online, resettable, reloadable."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from roadsight.core.checkpoint import load_model, save_checkpoint
from roadsight.core.config import config_to_dict
from roadsight.detect.model import build_detector
from roadsight.video.candidates import extract_candidates
from roadsight.video.model import TemporalDetector, VideoModelConfig, build_from_config


@pytest.fixture()
def make(tiny_detect_config):
    """``make(variant)``: a temporal model whose refinement heads are not zero (so it acts)."""
    return lambda variant: _model(variant, tiny_detect_config)


def _model(variant: str, detect_config) -> TemporalDetector:
    torch.manual_seed(0)
    detector = build_detector(detect_config.model, weights=None)
    # untrained: every score sits near the 1% prior, so keep all boxes to compare something
    detector.postprocess = dataclasses.replace(detector.postprocess, score_threshold=0.0)
    model = TemporalDetector(detector, VideoModelConfig(variant=variant, top_k=16, hidden=16,
                                                        feature_dim=8, conv_hidden=8,
                                                        conv_bottleneck=8))
    if model.refiner is not None:
        for p in (model.refiner.score_head.weight, model.refiner.box_head.weight):
            torch.nn.init.normal_(p, std=0.3)
    if model.convlstm is not None:
        torch.nn.init.normal_(model.convlstm.project.weight, std=0.3)
    return model.eval()


def _clip(n: int = 3) -> torch.Tensor:
    return torch.rand(n, 1, 3, 64, 128, generator=torch.Generator().manual_seed(1))


def test_detector_is_frozen_and_stays_in_eval_mode(make) -> None:
    model = make("FD")
    model.train()
    assert not model.detector.training and model.refiner.training
    assert all(not p.requires_grad for p in model.detector.parameters())
    assert any(p.requires_grad for p in model.refiner.parameters())


@pytest.mark.parametrize("variant", ["FD", "convlstm"])
def test_streaming_is_online_and_reset_forgets(make, variant: str) -> None:
    model = make(variant)
    clip = _clip()
    model.reset()
    first = [model(frame)[0]["scores"] for frame in clip]
    assert all(len(scores) > 0 for scores in first)
    # a different future does not change the past
    model.reset()
    other = [model(frame)[0]["scores"] for frame in (clip[0], clip[1], torch.rand(1, 3, 64, 128))]
    torch.testing.assert_close(other[1], first[1])
    # reset: frame 2 alone is scored as a first frame, not as after frames 0 and 1
    model.reset()
    alone = model(clip[2])[0]["scores"]
    outputs, _ = model.frame(clip[2], None)
    fresh = model.detections(outputs, [(64, 128)])[0]["scores"]
    torch.testing.assert_close(alone, fresh)


def test_history_changes_the_slot_output(make) -> None:
    model = make("D")
    clip = _clip()
    _, state = model.frame(clip[0], None)
    with_history, _ = model.frame(clip[1], state)
    without, _ = model.frame(clip[1], None)
    assert not torch.allclose(with_history["slots"].scores, without["slots"].scores)


def test_base_variant_is_the_detector_itself(make) -> None:
    model = make("base")
    image = _clip()[0]
    expected = model.detector(image)
    got = model(image)
    for key in ("boxes", "scores", "labels"):
        torch.testing.assert_close(got[0][key], expected[0][key])


def test_candidates_come_from_the_detector_scores(make) -> None:
    model = make("base")
    image = _clip()[0]
    candidates = extract_candidates(model.detector, image, k=16)
    _, logits, _ = model.detector.raw(image)
    assert candidates.boxes.shape == (1, 16, 4) and candidates.scores.shape == (1, 16, 2)
    assert candidates.features.shape[1] == model.detector.backbone.channels["fire9"]
    from roadsight.detect.postprocess import class_scores
    best = class_scores(logits, model.detector.loss.background).max(dim=-1).values
    torch.testing.assert_close(candidates.scores.max(dim=-1).values[0],
                               best[0].topk(16).values)


def test_checkpoint_rebuilds_the_whole_model(make, tiny_detect_config, tmp_path: Path) -> None:
    model = make("F")
    config = {"model": config_to_dict(model.config),
              "detector": config_to_dict(tiny_detect_config)}
    save_checkpoint(tmp_path / "v.pt", task="video", config=config, model=model)
    loaded = load_model(tmp_path / "v.pt", task="video")
    assert isinstance(loaded, TemporalDetector) and loaded.config.variant == "F"
    loaded.detector.postprocess = model.detector.postprocess  # the test's keep-all threshold
    clip = _clip()
    model.reset()
    loaded.reset()
    for frame in clip:
        torch.testing.assert_close(loaded(frame)[0]["scores"], model(frame)[0]["scores"])
    assert isinstance(build_from_config(config), TemporalDetector)


@pytest.mark.parametrize("variant", ["FD", "convlstm"])
def test_streaming_observed_frames_gives_what_streaming_gives(make, tiny_tracking: Path,
                                                               variant: str) -> None:
    """`video compare` scores every model on one set of observations: it must be exact."""
    from roadsight.video.evaluate import observe_sequences, stream_observed, stream_sequences

    model = make(variant)
    sequences = ["0000", "0001"]  # two sequences: the state is reset between them
    streamed = stream_sequences(model, tiny_tracking, sequences)
    replayed = stream_observed(model, observe_sequences(model, tiny_tracking, sequences))
    assert replayed.frame_ids == streamed.frame_ids
    assert sum(len(d) for d in streamed.detections) > 0
    for a, b in zip(replayed.detections, streamed.detections, strict=True):
        assert list(a.type) == list(b.type)
        assert torch.allclose(torch.as_tensor(a.bbox), torch.as_tensor(b.bbox), atol=1e-4)
        assert torch.allclose(torch.as_tensor(a.score), torch.as_tensor(b.score), atol=1e-5)


def test_observations_of_another_top_k_are_refused(make, tiny_tracking: Path) -> None:
    from roadsight.core.errors import RoadsightError
    from roadsight.video.evaluate import observe_sequences, stream_observed

    observed = observe_sequences(make("FD"), tiny_tracking, ["0000"])
    other = make("D")
    other.config = dataclasses.replace(other.config, top_k=8)
    with pytest.raises(RoadsightError, match="top_k=16"):
        stream_observed(other, observed)


def test_slot_variants_read_the_deepest_fused_tap_of_a_two_tap_fpn_detector(
        tiny_detect_config) -> None:
    from roadsight.core.config import apply_overrides

    config = apply_overrides(tiny_detect_config, ["model.backbone.taps=[fire11,fire5]",
                                                  "model.fpn_channels=16"])
    model = _model("FD", config)
    assert model.tap == "fire11"  # the deepest tap is the feature, whatever the listed order
    observed = model.observe(_clip()[0])
    assert observed.features.shape[1] == 16 and observed.stride == 16
    model.reset()
    assert len(model(_clip()[0])[0]["scores"]) > 0
