"""Data-parallel training under ``torchrun``: one process per device, one global batch per step.

``torchrun`` starts ``WORLD_SIZE`` copies of the command and tells each its ``RANK`` and
``LOCAL_RANK``. Every rank builds the same model from the same seed, takes its slice of the
step's *global* batch (``Shard.positions``) and ``DistributedDataParallel`` averages the
gradients, so a 2-process run computes the gradient of the 1-process run when each rank's loss
is the right share of the global loss:
- a mean over samples is right as it is (the shards are equal, so the mean of the rank means is
  the global mean);
- a sum divided by a count over the whole batch (a detector's positive anchors) divides by
  ``global_count`` instead, the count all ranks together would see, per rank;
- BatchNorm would normalise each rank's slice with its own statistics, so the model's
  BatchNorm layers are replaced for the run by ones that compute the statistics of the global
  batch: ``torch.nn.SyncBatchNorm`` on CUDA, and on CPU (where torch's refuses to run:
  "SyncBatchNorm expected input tensor to be on GPU") ``GlobalBatchNorm`` below;
- dropout would draw the same masks on every rank (their generators are equal), so its layers
  are replaced, on any number of ranks, by ``GlobalDropout``, which draws the mask of the
  global batch and keeps this rank's rows: sample ``i`` of a step gets the same mask alone or
  shared.
Nothing here runs in a single process: every helper is the identity there.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
from collections.abc import Iterator
from datetime import timedelta
from typing import Any

from roadsight.core.errors import RoadsightError

# Rank 0 evaluates alone between steps while the others wait in the next collective; a full
# validation pass must not look like a dead peer.
TIMEOUT = timedelta(hours=2)
_reducing = False  # True inside the forward pass of a training step (see ``counting_globally``)


@dataclasses.dataclass(frozen=True)
class Shard:
    """This process's part of a step: rank ``rank`` of ``world`` equal slices."""

    rank: int = 0
    world: int = 1

    def positions(self, batch_size: int) -> range:
        """Positions of the global batch that this rank computes (all of them on one rank)."""
        if batch_size % self.world:
            raise RoadsightError(f"batch size {batch_size} is not a multiple of the "
                                 f"{self.world} processes: the global batch is split in equal "
                                 f"parts (choose --batch-size {self.world}*k)")
        per = batch_size // self.world
        return range(self.rank * per, (self.rank + 1) * per)


WHOLE = Shard()  # the whole global batch: one process


def launched_world() -> tuple[int, int, int]:
    """``(rank, world_size, local_rank)`` as torchrun sets them; ``(0, 1, 0)`` otherwise."""
    return (int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)),
            int(os.environ.get("LOCAL_RANK", 0)))


def is_main_process() -> bool:
    """Rank 0 (or no torchrun): the process that writes files and prints."""
    rank, world, _ = launched_world()
    return rank == 0 or world == 1


def local_device(device: Any) -> Any:
    """``device`` for this rank: under torchrun a CUDA device is ``cuda:LOCAL_RANK`` (one
    process per GPU), made current so that a bare ``"cuda"`` means it too."""
    import torch

    device = torch.device(device)
    _, world, local_rank = launched_world()
    if device.type == "cuda" and world > 1:
        device = torch.device("cuda", local_rank)
        torch.cuda.set_device(device)
    return device


def init_distributed(device: Any) -> Shard:
    """Join the process group torchrun describes (nccl on CUDA, gloo on CPU); idempotent."""
    import torch
    import torch.distributed as dist

    world = launched_world()[1]
    if world == 1:
        return Shard()
    if not dist.is_available():
        raise RoadsightError("started by torchrun, but this torch build has no "
                             "torch.distributed")
    if not dist.is_initialized():
        cuda = torch.device(device).type == "cuda"
        dist.init_process_group("nccl" if cuda else "gloo", timeout=TIMEOUT,
                                device_id=torch.device(device) if cuda else None)
    return Shard(dist.get_rank(), dist.get_world_size())


def barrier() -> None:
    """Wait for every rank (nothing to wait for in one process)."""
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        dist.barrier()


def mean_over_ranks(values: Any) -> Any:
    """The mean over ranks of a float tensor (itself in one process)."""
    import torch.distributed as dist

    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return values
    values = values.clone()
    dist.all_reduce(values)
    return values / dist.get_world_size()


@contextlib.contextmanager
def counting_globally() -> Iterator[None]:
    """Inside: ``global_count`` reduces over ranks (the trainer wraps each training forward in
    it; evaluation, which rank 0 runs alone, stays outside and never waits on a peer)."""
    global _reducing
    previous, _reducing = _reducing, True
    try:
        yield
    finally:
        _reducing = previous


def global_count(count: Any) -> Any:
    """The global batch's total of ``count`` divided by the number of ranks.

    A loss ``sum / global_count(n)`` on each rank, averaged by DDP, is ``sum_all / n_all``:
    the 1-process loss. ``count`` is a tensor (no gradient flows through it); the result is a
    float32 tensor, since the per-rank share of an odd total is not a whole number.
    """
    import torch
    import torch.distributed as dist

    if not _reducing or not dist.is_initialized() or dist.get_world_size() == 1:
        return count.float()
    total = count.detach().clone().double()
    dist.all_reduce(total)
    return (total / dist.get_world_size()).to(torch.float32)


@functools.cache
def _global_batch_norm_class():
    import torch
    from torch.distributed.nn.functional import all_reduce

    class GlobalBatchNorm(torch.nn.modules.batchnorm._BatchNorm):
        """BatchNorm over the global batch of all ranks, with autograd, on any device.

        Two differentiable all-reduces (sums and counts, then squared deviations): the same
        two-pass statistics as the 1-process layer, whose gradient flows back to every rank's
        inputs. In eval mode, or alone, it is plain BatchNorm.
        """

        def _check_input_dim(self, input: torch.Tensor) -> None:
            if input.dim() < 2:
                raise ValueError(f"expected at least 2D input, got {input.dim()}D")

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            import torch.distributed as dist

            if not (self.training and dist.is_initialized() and dist.get_world_size() > 1):
                return super().forward(x)
            dims = [0, *range(2, x.dim())]
            shape = [1, -1] + [1] * (x.dim() - 2)
            n_local = torch.tensor([x.numel() / x.shape[1]], dtype=x.dtype, device=x.device)
            sums = all_reduce(torch.cat([x.sum(dims), n_local]))
            n = sums[-1]
            mean = sums[:-1] / n
            var = all_reduce(((x - mean.view(shape)) ** 2).sum(dims)) / n
            if self.track_running_stats:
                with torch.no_grad():
                    self.num_batches_tracked.add_(1)
                    momentum = (1.0 / float(self.num_batches_tracked) if self.momentum is None
                                else self.momentum)
                    self.running_mean.lerp_(mean.detach().to(self.running_mean.dtype),
                                            momentum)
                    unbiased = var.detach() * n / (n - 1).clamp(min=1)
                    self.running_var.lerp_(unbiased.to(self.running_var.dtype), momentum)
            y = (x - mean.view(shape)) * torch.rsqrt(var.view(shape) + self.eps)
            if self.affine:
                y = y * self.weight.view(shape) + self.bias.view(shape)
            return y

    return GlobalBatchNorm


def synchronise_batch_norm(model: Any, device: Any) -> Any:
    """Replace ``model``'s BatchNorm layers, in place, by global-batch ones (same state dict
    keys and values, so checkpoints stay plain)."""
    import torch

    if torch.device(device).type == "cuda":
        return torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
    cls = _global_batch_norm_class()

    def convert(module: torch.nn.Module) -> torch.nn.Module:
        out = module
        if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
            out = cls(module.num_features, module.eps, module.momentum, module.affine,
                      module.track_running_stats, device=None)
            if module.affine:
                out.weight, out.bias = module.weight, module.bias
            out.running_mean, out.running_var = module.running_mean, module.running_var
            out.num_batches_tracked = module.num_batches_tracked
            out.training = module.training
        for name, child in module.named_children():
            out.add_module(name, convert(child))
        return out

    return convert(model)


@functools.cache
def _global_dropout_class():
    import torch

    class GlobalDropout(torch.nn.Module):
        """Dropout whose mask is drawn for the global batch (dim 0 times the ranks), of which
        this rank keeps its rows; one process draws the same numbers, so it is the same mask.
        """

        def __init__(self, p: float) -> None:
            super().__init__()
            self.p = p

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            if not self.training or self.p == 0:
                return x
            import torch.distributed as dist

            rank, world = ((dist.get_rank(), dist.get_world_size()) if dist.is_initialized()
                           else (0, 1))
            n = x.shape[0]
            keep = torch.empty((n * world, *x.shape[1:]), device=x.device, dtype=x.dtype)
            keep = keep.bernoulli_(1 - self.p)[rank * n:(rank + 1) * n]
            return x * keep / (1 - self.p)

        def extra_repr(self) -> str:
            return f"p={self.p}"

    return GlobalDropout


def globalise_dropout(model: Any) -> Any:
    """Replace ``model``'s ``nn.Dropout`` layers, in place, by ``GlobalDropout`` (no state: the
    state dict does not change)."""
    import torch

    cls = _global_dropout_class()
    for module in list(model.modules()):
        for name, child in list(module.named_children()):
            if type(child) is torch.nn.Dropout:
                setattr(module, name, cls(child.p))
    return model
