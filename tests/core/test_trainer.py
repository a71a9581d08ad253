from __future__ import annotations

import pytest
import torch

from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.errors import RoadsightError, TrainingDiverged
from roadsight.core.seeding import seed_everything, step_rng
from roadsight.core.trainer import LoopConfig, fit

SEED = 3


def _parts():
    seed_everything(SEED)
    model = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Dropout(0.3),
                                torch.nn.Linear(8, 1))
    optim = torch.optim.SGD(model.parameters(), lr=0.05, momentum=0.9)
    sched = torch.optim.lr_scheduler.StepLR(optim, step_size=5, gamma=0.5)
    return model, optim, sched


def _batch_at(step):
    rng = step_rng(SEED, step)
    x = torch.from_numpy(rng.normal(size=(16, 4))).float()
    return x, x.sum(dim=1, keepdim=True)


def _loss_at(model, batch):
    x, y = batch
    mse = torch.nn.functional.mse_loss(model(x), y)
    return {"loss": mse, "mse": mse}


def _run(run_dir, steps, resume=False, evaluate=None, eval_every=0, workers=None):
    model, optim, sched = _parts()
    if resume:  # a resumed process starts from different global RNG state
        torch.manual_seed(999)
    fit(task="toy", run_dir=run_dir, model=model, optimizer=optim, scheduler=sched,
        config={"seed": SEED}, loop=LoopConfig(steps=steps, log_every=2, checkpoint_every=4,
                                               eval_every=eval_every, workers=workers),
        batch_at=_batch_at, loss_at=_loss_at, evaluate=evaluate, resume=resume,
        progress=False)
    return model


def test_resume_continues_bit_for_bit(tmp_path):
    straight = _run(tmp_path / "a", steps=12)
    _run(tmp_path / "b", steps=8)
    resumed = _run(tmp_path / "b", steps=12, resume=True)
    for p, q in zip(straight.parameters(), resumed.parameters(), strict=True):
        assert torch.equal(p, q)
    lines = (tmp_path / "b" / "metrics.csv").read_text().splitlines()
    assert [line.split(",")[0] for line in lines[1:]] == ["2", "4", "6", "8", "10", "12"]


def test_loader_workers_build_the_same_batches_and_resume_exactly(tmp_path):
    inline = _run(tmp_path / "a", steps=10)
    _run(tmp_path / "b", steps=6, workers=2)
    ahead = _run(tmp_path / "b", steps=10, resume=True, workers=2)
    for p, q in zip(inline.parameters(), ahead.parameters(), strict=True):
        assert torch.equal(p, q)


def test_evaluation_frequency_does_not_change_weights(tmp_path):
    def evaluate(model):
        torch.rand(3)  # consumes global RNG: must be isolated from training
        return {"score": 1.0}

    plain = _run(tmp_path / "a", steps=6)
    evaluated = _run(tmp_path / "b", steps=6, evaluate=evaluate, eval_every=1)
    for p, q in zip(plain.parameters(), evaluated.parameters(), strict=True):
        assert torch.equal(p, q)
    assert (tmp_path / "b" / "eval.csv").read_text().count("\n") == 1 + 6


def test_nan_loss_stops_naming_the_step_and_keeps_last_good_checkpoint(tmp_path):
    model, optim, _ = _parts()

    def loss_at(model, batch):
        out = _loss_at(model, batch)
        if loss_at.calls >= 5:
            out["loss"] = out["loss"] * float("nan")
        loss_at.calls += 1
        return out

    loss_at.calls = 0
    with pytest.raises(TrainingDiverged, match="at step 6"):
        fit(task="toy", run_dir=tmp_path, model=model, optimizer=optim, config={},
            loop=LoopConfig(steps=10, checkpoint_every=4), batch_at=_batch_at, loss_at=loss_at,
            progress=False)
    assert load_checkpoint(tmp_path / "checkpoints" / "last.pt")["step"] == 4


def test_best_checkpoint_follows_best_key(tmp_path):
    scores = iter([0.2, 0.9, 0.5])
    model, optim, _ = _parts()
    result = fit(task="toy", run_dir=tmp_path, model=model, optimizer=optim, config={},
                 loop=LoopConfig(steps=6, eval_every=2), batch_at=_batch_at, loss_at=_loss_at,
                 evaluate=lambda m: {"map": next(scores)}, best_key="map", progress=False)
    assert load_checkpoint(result.best_path)["step"] == 4
    assert result.last_metrics == {"map": 0.5}


def test_starting_over_an_existing_run_needs_resume(tmp_path):
    _run(tmp_path, steps=2)
    with pytest.raises(RoadsightError, match="pass --resume"):
        _run(tmp_path, steps=4)
