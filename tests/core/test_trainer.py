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


def _run(run_dir, steps, resume=False, evaluate=None, eval_every=0, workers=None,
         ema_decay=0.0):
    model, optim, sched = _parts()
    if resume:  # a resumed process starts from different global RNG state
        torch.manual_seed(999)
    fit(task="toy", run_dir=run_dir, model=model, optimizer=optim, scheduler=sched,
        config={"seed": SEED}, loop=LoopConfig(steps=steps, log_every=2, checkpoint_every=4,
                                               eval_every=eval_every, workers=workers,
                                               ema_decay=ema_decay),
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


def test_weight_average_is_what_the_checkpoint_serves_and_resumes_exactly(tmp_path):
    from roadsight.core.ema import warmup_decay

    # The average by hand: replay the same run, folding each step's weights in.
    model, optim, sched = _parts()
    average = {k: v.clone() for k, v in model.state_dict().items()}
    for step in range(1, 13):
        model.train()
        loss = _loss_at(model, _batch_at(step))["loss"]
        optim.zero_grad()
        loss.backward()
        optim.step()
        sched.step()
        if step == 1:
            average = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            d = warmup_decay(0.9, step - 1)
            average = {k: a + (v.detach() - a) * (1 - d)
                       for (k, a), v in zip(average.items(), model.state_dict().values(),
                                            strict=True)}
    trained = _run(tmp_path / "a", steps=12, ema_decay=0.9)
    state = load_checkpoint(tmp_path / "a" / "checkpoints" / "last.pt", "toy")
    for key, value in average.items():
        torch.testing.assert_close(state["model"][key], value)
        assert torch.equal(state["train_model"][key], trained.state_dict()[key])
    assert not torch.allclose(state["model"]["0.weight"], state["train_model"]["0.weight"])
    # Stopped at 8 and resumed: the same raw weights and the same average, bit for bit.
    _run(tmp_path / "b", steps=8, ema_decay=0.9)
    _run(tmp_path / "b", steps=12, resume=True, ema_decay=0.9)
    again = load_checkpoint(tmp_path / "b" / "checkpoints" / "last.pt", "toy")
    for key in average:
        assert torch.equal(again["model"][key], state["model"][key])
        assert torch.equal(again["train_model"][key], state["train_model"][key])
    _run(tmp_path / "c", steps=4)
    with pytest.raises(RoadsightError, match="without a weight average"):
        _run(tmp_path / "c", steps=8, resume=True, ema_decay=0.9)
    with pytest.raises(RoadsightError, match="saved with a weight average"):
        _run(tmp_path / "b", steps=16, resume=True)
