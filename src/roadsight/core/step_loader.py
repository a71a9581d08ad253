"""The batches of a run's steps through a ``torch.utils.data.DataLoader``.

A step's batch is a pure function of ``(seed, step)`` (and, under torchrun, of the rank's
shard), so the loader's "dataset" is the list of step numbers: workers can build the next
steps' batches ahead of the loop, in any process, without changing a single sample, and a
resumed run simply starts the list later. No sampler state exists to save.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable
from typing import Any

from roadsight.core.distributed import Shard
from roadsight.core.errors import RoadsightError


def _as_is(batch: Any) -> Any:
    """The loader's collate: a batch source returns whole batches (numpy stays numpy)."""
    return batch


def takes_shard(batch_at: Callable[..., Any]) -> bool:
    """Whether a batch source can build one rank's slice (``batch_at(step, shard=...)``)."""
    try:
        return "shard" in inspect.signature(batch_at).parameters
    except (TypeError, ValueError):
        return False


class _Steps:
    """Map-style dataset whose item ``step`` is that step's (sharded) batch."""

    def __init__(self, batch_at: Callable[..., Any], shard: Shard) -> None:
        self.batch_at, self.shard = batch_at, shard

    def __getitem__(self, step: int) -> Any:
        if self.shard.world == 1:
            return self.batch_at(step)
        return self.batch_at(step, shard=self.shard)


def step_batches(batch_at: Callable[..., Any], steps: range, shard: Shard, *, workers: int,
                 pin_memory: bool) -> Iterable[Any]:
    """The batches of ``steps`` in order, built by ``workers`` processes (0: in this one)."""
    if shard.world > 1 and not takes_shard(batch_at):
        raise RoadsightError("this task's batches cannot be split across processes (its "
                             "batch source takes no shard); run it without torchrun")
    import torch

    return torch.utils.data.DataLoader(
        _Steps(batch_at, shard), batch_size=None, sampler=list(steps), num_workers=workers,
        collate_fn=_as_is, pin_memory=pin_memory,
        prefetch_factor=2 if workers else None,
        # Its own generator: the loader draws a seed for its workers when it starts, which
        # from the global one would shift the model's random stream on every resume.
        generator=torch.Generator().manual_seed(0))
