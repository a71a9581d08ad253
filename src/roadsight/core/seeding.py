"""Seeding and RNG state capture.

Two kinds of randomness, kept apart on purpose:
- *data* randomness (which frames, which augmentation) comes from ``step_rng(seed, step)``, a
  pure function of the step, so a resumed run sees exactly the batches it would have seen;
- *model* randomness (dropout, init) uses the global torch / numpy / random generators, whose
  state ``capture_rng_state`` stores in checkpoints as tensors and plain ints, which
  ``torch.load(weights_only=True)`` accepts.
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np


def step_rng(seed: int, step: int, stream: int = 0) -> np.random.Generator:
    """The generator for data of ``step``: independent of every other step and of history."""
    return np.random.default_rng([int(seed), int(step), int(stream)])


def sample_rng(seed: int, step: int, position: int) -> np.random.Generator:
    """The generator of sample ``position`` of step ``step``'s global batch: the same whichever
    process builds that sample (so a step's batch does not depend on how many share it)."""
    return np.random.default_rng([int(seed), int(step), 0, int(position)])


def seed_everything(seed: int) -> None:
    """Seed Python, numpy's legacy global generator and torch (CPU and CUDA)."""
    import torch

    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def capture_rng_state() -> dict[str, Any]:
    """Global RNG states as tensors / ints / lists only (weights_only-loadable)."""
    import torch

    py_version, py_state, py_gauss = random.getstate()
    _, np_key, np_pos, np_has_gauss, np_gauss = np.random.get_state(legacy=True)
    state: dict[str, Any] = {
        "python": [py_version, list(py_state), py_gauss],
        "numpy": [[int(k) for k in np_key], int(np_pos), int(np_has_gauss), float(np_gauss)],
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: dict[str, Any]) -> None:
    """Inverse of ``capture_rng_state``."""
    import torch

    py_version, py_state, py_gauss = state["python"]
    random.setstate((py_version, tuple(py_state), py_gauss))
    np_key, np_pos, np_has_gauss, np_gauss = state["numpy"]
    np.random.set_state(("MT19937", np.asarray(np_key, dtype=np.uint32), np_pos, np_has_gauss,
                         np_gauss))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
