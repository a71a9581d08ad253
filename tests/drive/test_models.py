"""The five heads are wired as our reading of Figs. 5.1-5.4 says; streaming equals batch."""

from __future__ import annotations

import urllib.error
from pathlib import Path

import numpy as np
import pytest
import torch

from roadsight import load
from roadsight.core.checkpoint import save_checkpoint
from roadsight.core.config import config_to_dict
from roadsight.core.errors import ConfigError, RoadsightError
from roadsight.drive.backbones import BackboneConfig, build_backbone
from roadsight.drive.config import DriveConfig
from roadsight.drive.models import (
    TABLE_ROWS,
    ModelConfig,
    build_model,
    check_model_config,
    frames_to_tensor,
    parse_arch,
    steering_loss,
)

N, M, H, W = 2, 6, 40, 80


def model_for(arch: str, feedback: str | None = None, backbone: str = "sim"):
    torch.manual_seed(0)
    return build_model(ModelConfig(arch=arch, feedback=feedback, hidden=8,
                                   backbone=BackboneConfig(name=backbone)))


def frames(seed: int = 0) -> torch.Tensor:
    return torch.rand(N, M, 3, H, W, generator=torch.Generator().manual_seed(seed))


def targets() -> torch.Tensor:
    return torch.linspace(-1, 1, N * M * 2).view(N, M, 2)


@pytest.mark.parametrize(("label", "arch", "feedback"), [r[:3] for r in TABLE_ROWS])
def test_every_table_row_outputs_steering_and_throttle(label, arch, feedback) -> None:
    model = model_for(arch, feedback)
    assert model(frames(), targets()).shape == (N, M, 2)


def test_skip_first_lstm_sees_only_fed_back_ground_truth() -> None:
    model = model_for("l2fbskip", "gt").train()
    model.backbone.body[6].p = 0.0  # dropout off: same features for the same frames
    _, h1 = model(frames(0), targets(), return_hidden=True)
    out2, h1_other = model(frames(1), targets(), return_hidden=True)
    torch.testing.assert_close(h1, h1_other)  # other images, same LSTM1
    out1, _ = model(frames(0), targets(), return_hidden=True)
    assert not torch.allclose(out1, out2)  # ... but LSTM2 does see the images


def test_skip_pre_feedback_carries_the_image_into_lstm1_one_step_later() -> None:
    model = model_for("l2fbskip", "pre").eval()
    _, h1 = model(frames(0), return_hidden=True)
    _, h1_other = model(frames(1), return_hidden=True)
    torch.testing.assert_close(h1[:, 0], h1_other[:, 0])  # y_{-1} = 0 for both
    assert not torch.allclose(h1[:, 1:], h1_other[:, 1:])


@pytest.mark.parametrize("arch", ["l2", "l2fb"])
def test_first_lstm_sees_the_image_in_l2_and_l2fb(arch) -> None:
    model = model_for(arch, "gt" if arch == "l2fb" else None).eval()
    _, h1 = model(frames(0), return_hidden=True)
    _, h1_other = model(frames(1), return_hidden=True)
    assert not torch.allclose(h1[:, 0], h1_other[:, 0])


def test_gt_feedback_changes_training_output_and_never_evaluation() -> None:
    model = model_for("l2fb", "gt")
    model.backbone.body[6].p = 0.0
    model.train()
    with_gt = model(frames(), targets())
    other_gt = model(frames(), -targets())
    assert not torch.allclose(with_gt[:, 1:], other_gt[:, 1:])
    torch.testing.assert_close(with_gt[:, 0], other_gt[:, 0])  # y_{-1} = 0, not the truth
    model.eval()
    torch.testing.assert_close(model(frames(), targets()), model(frames(), None))


def test_base_cnn_output_depends_only_on_its_own_frame() -> None:
    model = model_for("base").eval()
    x = frames(0)
    y = x.clone()
    y[:, 0] = torch.rand(N, 3, H, W)
    torch.testing.assert_close(model(x)[:, 1:], model(y)[:, 1:])


def test_l1_feeds_back_its_own_output() -> None:
    model = model_for("l1").train()
    assert model.feedback == "pre"
    model.backbone.body[6].p = 0.0
    torch.testing.assert_close(model(frames(), targets()), model(frames(), -targets()))


@pytest.mark.parametrize(("arch", "feedback", "backbone"), [
    ("base", None, "sim"), ("l1", None, "sim"), ("l2", None, "sim"), ("l2fb", "gt", "sim"),
    ("l2fbskip", "pre", "sim"), ("l2fbskip", "gt", "pilotnet")])
def test_streaming_one_frame_at_a_time_equals_batch(arch, feedback, backbone) -> None:
    model = model_for(arch, feedback, backbone).eval()
    x = frames(3)[:1]
    uint8 = (x[0].permute(0, 2, 3, 1) * 255).round().to(torch.uint8).numpy()
    batch = model(frames_to_tensor(uint8)[None])[0]
    model.reset()
    streamed = torch.tensor([model.step(frame) for frame in uint8])
    torch.testing.assert_close(streamed, batch, rtol=1e-5, atol=1e-5)
    model.reset()
    assert model.step(uint8[0]) == pytest.approx(tuple(batch[0].tolist()), abs=1e-5)


def test_step_resizes_a_full_simulator_frame() -> None:
    model = model_for("l2fbskip", "gt").eval()
    frame = np.random.default_rng(0).integers(0, 255, (160, 320, 3), dtype=np.uint8)
    steering, throttle = model.step(frame)
    assert np.isfinite([steering, throttle]).all()


def test_loss_is_eq_5_1_with_masked_throttle() -> None:
    pred = torch.tensor([[[0.5, 1.0], [0.0, 0.2]]])
    steering = torch.tensor([[0.0, 1.0]])
    throttle = torch.tensor([[0.0, 0.0]])
    mask = torch.tensor([[1.0, 0.0]])
    terms = steering_loss(pred, steering, throttle, mask)
    # steering: (0.25 + 1) / 2; throttle: (1 * 1 + 0.04 * 0) / 2
    assert terms["steering"].item() == pytest.approx(0.625)
    assert terms["throttle"].item() == pytest.approx(0.5)
    assert terms["loss"].item() == pytest.approx(1.125)


def test_architecture_names_and_feedback_rules() -> None:
    assert parse_arch("l2-fb-skip-gt") == ("l2fbskip", "gt")
    assert parse_arch("L2 Fb PRE") == ("l2fb", "pre")
    assert parse_arch("Base CNN") == ("base", None)
    with pytest.raises(ConfigError, match="unknown architecture"):
        parse_arch("l3")
    with pytest.raises(ConfigError, match="takes no --feedback"):
        check_model_config(ModelConfig(arch="base", feedback="gt"))
    with pytest.raises(ConfigError, match="needs 'gt' or 'pre'"):
        check_model_config(ModelConfig(arch="l2fb", feedback="teacher"))
    assert check_model_config(ModelConfig(arch="l2fb")).feedback == "gt"
    assert check_model_config(ModelConfig(arch="base")).feedback is None


def test_checkpoint_rebuilds_the_same_model(tmp_path: Path) -> None:
    config = DriveConfig(model=ModelConfig(arch="l2fbskip", feedback="pre", hidden=8))
    torch.manual_seed(1)
    model = build_model(config.model).eval()
    save_checkpoint(tmp_path / "m.pt", task="drive", config=config_to_dict(config), model=model)
    again = load(tmp_path / "m.pt")
    torch.testing.assert_close(again(frames()), model(frames()))


@pytest.mark.slow
def test_vgg16_builds_frozen_without_weights() -> None:
    backbone = build_backbone(BackboneConfig(name="vgg16", weights=None))
    assert backbone.out_features == 4096
    assert not any(p.requires_grad for p in backbone.parameters())
    assert not backbone.train().training  # frozen: stays in eval mode


def test_offline_imagenet_weights_are_a_clear_error(monkeypatch: pytest.MonkeyPatch,
                                                    tmp_path: Path) -> None:
    def offline(*args, **kwargs):
        raise urllib.error.URLError("no network")

    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", offline)
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path))
    with pytest.raises(RoadsightError, match=r"vgg16-397923af\.pth.*--weights PATH"):
        build_backbone(BackboneConfig(name="vgg16", weights="imagenet"))
    with pytest.raises(RoadsightError, match="no such file"):
        build_backbone(BackboneConfig(name="vgg16", weights=str(tmp_path / "none.pth")))


def test_bench_times_every_architecture() -> None:
    from roadsight.drive.bench import bench_drive, format_speed

    rows = bench_drive(("sim",), repeats=2, train_steps=1)
    assert [r.label for r in rows] == [r[0] for r in TABLE_ROWS]
    assert all(r.step_ms_sized > 0 and r.train_frames_per_s > 0 for r in rows)
    assert "L2 Fb Skip GT" in format_speed(rows, 1)


@pytest.mark.parametrize("arch", ["base", "l2fbskip"])
def test_motion_input_streams_like_the_training_window(arch: str) -> None:
    torch.manual_seed(0)
    model = build_model(ModelConfig(arch=arch, hidden=8, frame_size=(H, W),
                                    backbone=BackboneConfig(motion=2))).eval()
    x = frames(4)[:1]
    uint8 = (x[0].permute(0, 2, 3, 1) * 255).round().to(torch.uint8).numpy()
    batch = model(frames_to_tensor(uint8)[None])[0]
    streamed = torch.tensor([model.step(frame) for frame in uint8])
    torch.testing.assert_close(streamed, batch, rtol=1e-5, atol=1e-5)
    # Chunks (open-loop evaluation) remember the frames across calls, as step() does.
    model.reset()
    feats = frames_to_tensor(uint8)
    chunked = torch.cat([model.live_features(feats[:3]), model.live_features(feats[3:])])
    torch.testing.assert_close(chunked, model.features(feats[None])[0])
    # The earlier frame matters: the same last frame after different history differs.
    model.reset()
    still = torch.tensor([model.step(uint8[-1]) for _ in range(3)])
    assert not torch.allclose(still[-1], streamed[-1], atol=1e-4)


def test_motion_is_a_simulator_cnn_option() -> None:
    with pytest.raises(RoadsightError, match="sim-backbone"):
        build_backbone(BackboneConfig(name="pilotnet", motion=2))


@pytest.mark.parametrize("moved", [2, -3])
def test_correlation_layer_measures_the_sideways_shift_between_frames(moved: int) -> None:
    from roadsight.drive.backbones import SimulatorCNN

    net = SimulatorCNN(BackboneConfig(motion=1, correlation=4))
    earlier = torch.rand(1, 3, 40, 80)
    current = torch.roll(earlier, moved, dims=-1)  # content moved sideways by `moved` px
    costs = net.shift_costs(torch.cat([current, earlier], 1))[0]
    assert int(costs[:9].argmin()) - 4 == moved  # the cost curve's minimum is the shift
    shift = float(costs[9] - costs[10])
    assert shift == pytest.approx(moved, abs=0.3)
    with pytest.raises(RoadsightError, match="motion"):
        SimulatorCNN(BackboneConfig(correlation=4))


def test_correlation_streams_like_the_training_window() -> None:
    torch.manual_seed(0)
    model = build_model(ModelConfig(arch="l2fbskip", hidden=8, frame_size=(H, W),
                                    backbone=BackboneConfig(motion=1, correlation=3))).eval()
    uint8 = (frames(4)[0].permute(0, 2, 3, 1) * 255).round().to(torch.uint8).numpy()
    batch = model(frames_to_tensor(uint8)[None])[0]
    streamed = torch.tensor([model.step(frame) for frame in uint8])
    torch.testing.assert_close(streamed, batch, rtol=1e-5, atol=1e-5)
