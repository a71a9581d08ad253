"""The training recipe's parts: scheduled sampling switches the fed-back value from GT to
PRE as configured, hidden labels leave the loss, the curve sampler draws curves, keyboard
data is detected, and a run without validation rows writes only last.pt and says so."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from roadsight.core.trainer import LoopConfig
from roadsight.datasets.steering import (
    SequenceConfig,
    SteeringSequences,
    looks_keyboard_driven,
    split_curved,
)
from roadsight.drive.config import DriveConfig, ExposureConfig
from roadsight.drive.memory import bound_heap
from roadsight.drive.models import ModelConfig, build_model, steering_loss
from roadsight.drive.train import make_loss_at, own_share, train
from roadsight.formats.udacity import read_driving_log


def fed_back(model, batch, loss_at) -> torch.Tensor:
    """The steering LSTM1 receives at every step (l2fbskip: LSTM1's input is y_{t-1} alone)."""
    seen = []
    hook = model.lstm1.register_forward_hook(lambda _m, args, _o: seen.append(args[0][:, 0]))
    loss_at(model, batch)
    hook.remove()
    return torch.stack(seen, 1).detach()


def test_scheduled_sampling_switches_fed_back_value_from_gt_to_pre() -> None:
    torch.manual_seed(0)
    model = build_model(ModelConfig(arch="l2fbskip", feedback="gt", hidden=8,
                                    frame_size=(16, 32)))
    model.train()
    model.backbone.body[6].p = 0.0  # no dropout: the second pass repeats the first exactly
    n, m = 3, 6
    rng = np.random.default_rng(0)
    steering = rng.uniform(-1, 1, (n, m))
    batch = {"frames": rng.integers(0, 255, (n, m, 16, 32, 3), dtype=np.uint8),
             "steering": steering, "throttle": np.full((n, m), 0.5),
             "throttle_mask": np.ones((n, m)), "steering_mask": np.ones((n, m))}
    schedule = ExposureConfig(own_start=0.0, own_end=1.0)
    loss_at = make_loss_at(torch.device("cpu"), "l1", schedule, steps=11, seed=0)
    with torch.no_grad():
        own_out = model(torch.as_tensor(batch["frames"]).movedim(-1, -3).float() / 255)[..., 0]
    first = fed_back(model, {**batch, "step": np.int64(1)}, loss_at)
    last = fed_back(model, {**batch, "step": np.int64(11)}, loss_at)
    middle = fed_back(model, {**batch, "step": np.int64(6)}, loss_at)
    assert torch.all(first[:, 0] == 0) and torch.all(last[:, 0] == 0)  # y_{-1} = 0
    truth = torch.as_tensor(steering, dtype=torch.float32)
    torch.testing.assert_close(first[:, 1:], truth[:, :-1])  # step 1: all ground truth
    torch.testing.assert_close(last[:, 1:], own_out[:, :-1])  # last step: all own outputs
    is_truth = torch.isclose(middle[:, 1:], truth[:, :-1])
    assert 0 < is_truth.float().mean() < 1  # halfway: a mix
    assert own_share(schedule, 6, 11) == pytest.approx(0.5)
    # A PRE model ignores the schedule: it always feeds back its own output.
    model.feedback = "pre"
    torch.testing.assert_close(fed_back(model, {**batch, "step": np.int64(1)}, loss_at)[:, 1:],
                               own_out[:, :-1])


def test_noise_on_fed_back_ground_truth() -> None:
    torch.manual_seed(0)
    model = build_model(ModelConfig(arch="l2fbskip", feedback="gt", hidden=8))
    n, m = 2, 5
    batch = {"frames": np.zeros((n, m, 40, 80, 3), dtype=np.uint8),
             "steering": np.zeros((n, m)), "throttle": np.zeros((n, m)),
             "throttle_mask": np.ones((n, m)), "step": np.int64(1)}
    loss_at = make_loss_at(torch.device("cpu"), "l1", ExposureConfig(noise=0.1), steps=2)
    values = fed_back(model, batch, loss_at)[:, 1:]
    assert 0.02 < values.std() < 0.3


def test_hidden_labels_leave_the_loss() -> None:
    pred = torch.tensor([[[0.0, 0.0], [1.0, 0.0]]])
    steering = torch.tensor([[0.0, float("nan")]])
    mask = torch.tensor([[1.0, 0.0]])
    zeros = torch.zeros(1, 2)
    for kind in ("mse", "l1", "huber"):
        loss = steering_loss(pred, steering, zeros, zeros, kind, mask)["loss"]
        assert loss.item() == 0.0


def test_curved_sampler_draws_the_configured_share(tiny_log: Path) -> None:
    log = read_driving_log(tiny_log)
    config = SequenceConfig(sequences=8, frames=5, curved_share=1.0, curve_threshold=0.9)
    data = SteeringSequences(log, config, seed=0)
    curved, straight = split_curved(log, data.starts, 5, 0.9)
    assert len(curved) and len(straight)
    for step in range(1, 6):
        starts, _ = data.draw(step)
        assert set(starts.tolist()) <= set(curved.tolist())


def test_keyboard_data_is_detected() -> None:
    keyboard = np.r_[np.zeros(80), np.full(20, -0.25)]
    assert looks_keyboard_driven(keyboard) == (True, 0.8)
    assert not looks_keyboard_driven(np.sin(np.arange(100) / 7))[0]


def test_no_validation_rows_writes_only_last_and_says_so(tiny_log: Path, tmp_path: Path
                                                         ) -> None:
    (tmp_path / "run/checkpoints").mkdir(parents=True)
    (tmp_path / "run/checkpoints/best.pt").write_bytes(b"stale")
    config = DriveConfig(data=str(tiny_log), test=0.2, val=0.0, seed=1,
                         sequences=SequenceConfig(sequences=2, frames=5),
                         model=ModelConfig(arch="base", hidden=8),
                         loop=LoopConfig(steps=2, log_every=1, checkpoint_every=1))
    result = train(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run/checkpoints/best.pt").exists()
    assert (tmp_path / "run/checkpoints/last.pt").exists()
    said = [n for n in result.notes if "no validation rows" in n]
    assert len(said) == 1 and "best.pt" in said[0]
    with_val = train(DriveConfig(**{**config.__dict__, "val": 0.2}), tmp_path / "v",
                     progress=False)
    assert (tmp_path / "v/checkpoints/best.pt").exists()
    assert not any("no validation rows" in n for n in with_val.notes)


def test_bound_heap_sets_glibc_threshold() -> None:
    import platform

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt is glibc's")
    assert bound_heap()
