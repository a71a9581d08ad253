"""Which samples a training step takes: one rule for every batch source, so resume is exact."""

from __future__ import annotations

import numpy as np


def epoch_indices(n: int, batch_size: int, seed: int, step: int, stream: int) -> list[int]:
    """Sample indices of step ``step`` (1-based): positions ``(step-1)·B … step·B-1`` of an
    endless sequence of epochs, each a permutation of ``range(n)`` drawn from
    ``(seed, epoch, stream)`` alone — a pure function of the step, with no sampler state to save.
    ``stream`` keeps the orders of different datasets trained with one seed apart."""
    orders: dict[int, np.ndarray] = {}
    out = []
    for position in range((step - 1) * batch_size, step * batch_size):
        epoch, offset = divmod(position, n)
        if epoch not in orders:  # a step spans at most a few epochs: draw each once
            orders[epoch] = np.random.default_rng([seed, epoch, stream]).permutation(n)
        out.append(int(orders[epoch][offset]))
    return out
