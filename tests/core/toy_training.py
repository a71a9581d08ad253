"""A toy training run for the SIGKILL test: ``python toy_training.py RUN_DIR STEPS [resume]``."""

from __future__ import annotations

import sys

import torch

from roadsight.core.seeding import seed_everything, step_rng
from roadsight.core.trainer import LoopConfig, fit

SEED = 5


def batch_at(step: int):
    x = torch.from_numpy(step_rng(SEED, step).normal(size=(32, 6))).float()
    return x, torch.sin(x).sum(dim=1, keepdim=True)


def loss_at(model, batch):
    x, y = batch
    return {"loss": torch.nn.functional.mse_loss(model(x), y)}


def main() -> None:
    run_dir, steps = sys.argv[1], int(sys.argv[2])
    resume = len(sys.argv) > 3
    seed_everything(SEED)
    model = torch.nn.Sequential(torch.nn.Linear(6, 16), torch.nn.Dropout(0.2),
                                torch.nn.Linear(16, 1))
    optim = torch.optim.Adam(model.parameters(), lr=1e-2)
    fit(task="toy", run_dir=run_dir, model=model, optimizer=optim, config={"seed": SEED},
        loop=LoopConfig(steps=steps, checkpoint_every=3, log_every=1), batch_at=batch_at,
        loss_at=loss_at, resume=resume, progress=False)


if __name__ == "__main__":
    main()
