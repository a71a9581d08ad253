"""The one training loop every task shares: steps, checkpoints, exact resume, NaN stop, logs.

Each task keeps its own plain step code (``batch_at`` and ``loss_at``); this file only does
what would otherwise be copied between them. Exact resume rests on two rules:
1. the batch of step ``s`` is a pure function of ``(seed, s)`` — ``batch_at(s)`` — so a
   resumed run sees the same data in the same order without replaying a sampler;
2. everything else that is random (dropout, ...) draws from the global generators, whose state
   is saved in every checkpoint and restored on resume.
Evaluation runs between steps with the generators saved and restored around it, so evaluating
more or less often never changes the weights.

Under ``torchrun`` the same loop is data parallel (``core.distributed``): every rank takes its
slice of each step's global batch (``batch_at(step, shard=...)``), the model is wrapped in
``DistributedDataParallel``, the logged terms are averaged over ranks, and rank 0 alone writes
the run folder and draws the progress bar. Every rank keeps the same generator states, so the
checkpoint of rank 0 resumes any number of ranks.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from roadsight.core import distributed
from roadsight.core.atomic import atomic_write_text
from roadsight.core.checkpoint import load_checkpoint, save_checkpoint
from roadsight.core.ema import averaged_model
from roadsight.core.errors import RoadsightError, TrainingDiverged
from roadsight.core.step_loader import step_batches

# Test hook: with this variable set to k, rank 0 writes ``RUN/halted`` after step k (and its
# checkpoint, when k is a checkpoint step) and then sleeps until it is killed, so that a kill
# test stops a run mid-way by design instead of racing a clock on a loaded machine.
HALT_AFTER_STEP = "ROADSIGHT_HALT_AFTER_STEP"


@dataclasses.dataclass
class LoopConfig:
    """How long to train and how often to log, evaluate and checkpoint."""

    steps: int = 1000
    log_every: int = 10
    checkpoint_every: int = 100
    eval_every: int = 0  # 0: evaluate only once, at the end
    # The speed settings below are None for "chosen for the device": on for CUDA, off on CPU.
    amp: bool | None = None  # autocast (see amp_dtype)
    # auto: bfloat16 where the GPU has it (and on CPU), else float16 with a GradScaler
    amp_dtype: Literal["auto", "bf16", "fp16"] = "auto"
    # NHWC weights: oneDNN's CPU convolution, BatchNorm and max-pooling kernels are faster in
    # this layout (SqueezeNet trunk forward + backward, 8 x 1248x384, one thread: 5.4 s ->
    # 4.3 s in float32, 2.0 s with bfloat16 autocast), and so are cuDNN's tensor-core kernels.
    # Values are unchanged; only speed.
    channels_last: bool | None = None
    workers: int | None = None  # DataLoader processes building the next steps' batches
    pin_memory: bool | None = None  # page-locked batches for faster host -> GPU copies
    grad_clip: float | None = None
    # > 0: keep an exponential moving average of the weights with this decay (core.ema); it is
    # what evaluation sees and what the checkpoints' "model" holds. 0: off.
    ema_decay: float = 0.0


@dataclasses.dataclass(frozen=True)
class Speed:
    """The speed settings of a run, resolved for its device (``LoopConfig``'s None = auto)."""

    amp: bool
    amp_dtype: Any
    scaler: bool
    channels_last: bool
    workers: int
    pin_memory: bool


def resolve_speed(loop: LoopConfig, device: Any) -> Speed:
    """``loop``'s speed settings for ``device``: on a GPU mixed precision, channels_last,
    pinned memory and up to 4 loader workers per process; on CPU all off."""
    import torch

    cuda = torch.device(device).type == "cuda"
    amp = cuda if loop.amp is None else loop.amp
    name = loop.amp_dtype
    if name == "auto":
        name = "bf16" if not cuda or torch.cuda.is_bf16_supported() else "fp16"
    dtype = torch.bfloat16 if name == "bf16" else torch.float16
    if loop.workers is not None and loop.workers < 0:
        raise RoadsightError(f"workers must be 0 (load in the training process) or more, not "
                             f"{loop.workers}")
    per_node = int(os.environ.get("LOCAL_WORLD_SIZE", 1))
    workers = loop.workers if loop.workers is not None else (
        min(4, (os.cpu_count() or 1) // per_node) if cuda else 0)
    return Speed(amp=amp, amp_dtype=dtype, scaler=amp and cuda and dtype == torch.float16,
                 channels_last=cuda if loop.channels_last is None else loop.channels_last,
                 workers=workers, pin_memory=cuda if loop.pin_memory is None else
                 loop.pin_memory)


@dataclasses.dataclass
class FitResult:
    """What ``fit`` leaves behind."""

    step: int
    last_metrics: dict[str, float]
    last_path: Path
    best_path: Path | None


def _truncate_csv(path: Path, step: int) -> None:
    """Drop log rows written after ``step`` (they belong to the part of the run being redone)."""
    if not path.exists():
        return
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        return
    kept = [rows[0]] + [row for row in rows[1:] if row and int(row[0]) <= step]
    atomic_write_text(path, "".join(",".join(row) + "\n" for row in kept))


class _CsvLog:
    """Append-only CSV whose columns are fixed by its first row."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.columns: list[str] | None = None
        if path.exists() and path.stat().st_size:
            with path.open(newline="", encoding="utf-8") as handle:
                self.columns = next(csv.reader(handle))

    def write(self, row: dict[str, Any]) -> None:
        if self.columns is None:
            self.columns = list(row)
            with self.path.open("w", encoding="utf-8") as handle:
                handle.write(",".join(self.columns) + "\n")
        values = [row.get(name, "") for name in self.columns]
        text = ",".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in values)
        with self.path.open("a", encoding="utf-8") as handle:
            handle.write(text + "\n")


def _improved(value: float, best: float | None, mode: str) -> bool:
    if best is None:
        return True
    return value > best if mode == "max" else value < best


def fit(*, task: str, run_dir: str | Path, model: Any, optimizer: Any, scheduler: Any = None,
        config: dict[str, Any], loop: LoopConfig, batch_at: Callable[..., Any],
        loss_at: Callable[[Any, Any], dict[str, Any]],
        evaluate: Callable[[Any], dict[str, float]] | None = None, best_key: str | None = None,
        best_mode: str = "max", resume: bool = False, device: Any = "cpu",
        progress: bool = True) -> FitResult:
    """Train ``model`` for ``loop.steps`` optimizer steps (step numbers 1..steps).

    ``batch_at(step)`` returns the batch of that step (a pure function of the seed and step);
    to train under torchrun it also takes ``shard=`` (a ``core.distributed.Shard``) and returns
    that rank's part of the step's global batch, each sample a function of its position in it.
    ``loss_at(model, batch)`` returns a dict of scalar tensors with the total under ``"loss"``;
    a mean over samples, or a sum divided by ``core.distributed.global_count`` of a count.
    With ``resume=True`` the run continues from ``run_dir/checkpoints/last.pt`` bit for bit.
    """
    import torch
    from tqdm import tqdm

    from roadsight.core.seeding import capture_rng_state, restore_rng_state

    if best_mode not in ("max", "min"):
        raise ValueError(f"best_mode must be 'max' or 'min', not {best_mode!r}")
    for name in ("steps", "log_every", "checkpoint_every"):
        if getattr(loop, name) < 1:
            raise RoadsightError(f"{name} must be at least 1, not {getattr(loop, name)}")
    if loop.eval_every < 0:
        raise RoadsightError(f"eval_every must be 0 (only at the end) or more, not "
                             f"{loop.eval_every}")
    run_dir = Path(run_dir)
    ckpt_dir = run_dir / "checkpoints"
    last_path, best_path = ckpt_dir / "last.pt", ckpt_dir / "best.pt"
    device = distributed.local_device(device)
    shard = distributed.init_distributed(device)
    main = shard.rank == 0
    speed = resolve_speed(loop, device)
    distributed.globalise_dropout(model)  # in one process too: the same masks either way
    if speed.channels_last:
        model.to(device, memory_format=torch.channels_last)
    else:
        model.to(device)
    scaler = torch.amp.GradScaler("cuda", enabled=speed.scaler)
    if not 0.0 <= loop.ema_decay < 1.0:
        raise RoadsightError(f"ema_decay must be in [0, 1) (0: off), not {loop.ema_decay}")
    ema = averaged_model(model, loop.ema_decay) if loop.ema_decay > 0 else None
    served = ema.module if ema is not None else model  # what evaluation and "model" see

    start, best_value, last_metrics = 0, None, {}
    if resume:
        if not last_path.exists():
            raise RoadsightError(f"{last_path}: nothing to resume (no last checkpoint)")
        state = load_checkpoint(last_path, task)
        if ema is not None:
            if "train_model" not in state:
                raise RoadsightError(f"{last_path}: saved without a weight average; resume it "
                                     f"with loop.ema_decay=0 as it was trained")
            model.load_state_dict(state["train_model"])
            ema.module.load_state_dict(state["model"])
            ema.n_averaged.fill_(state["ema_updates"])
        elif "train_model" in state:
            raise RoadsightError(f"{last_path}: saved with a weight average; resume it with "
                                 f"the loop.ema_decay it was trained with")
        else:
            model.load_state_dict(state["model"])
        if state["optimizer"] is not None:
            optimizer.load_state_dict(state["optimizer"])
        if scheduler is not None and state["scheduler"] is not None:
            scheduler.load_state_dict(state["scheduler"])
        start = state["step"]
        last_metrics = dict(state["metrics"])
        best_value = last_metrics.get("best")
        restore_rng_state(state["rng"])
        if main:
            _truncate_csv(run_dir / "metrics.csv", start)
            _truncate_csv(run_dir / "eval.csv", start)
    elif last_path.exists():
        raise RoadsightError(f"{run_dir}: a run already exists there; pass --resume to "
                             f"continue it or choose another --name")
    if main:
        import yaml

        ckpt_dir.mkdir(parents=True, exist_ok=True)
        # world_size: how this launch ran (core.config drops it when the file is read back).
        atomic_write_text(run_dir / "config.yaml",
                          yaml.safe_dump({**config, "world_size": shard.world}, sort_keys=False))
    distributed.barrier()  # every rank has read last.pt before rank 0 may replace it
    train_log, eval_log = _CsvLog(run_dir / "metrics.csv"), _CsvLog(run_dir / "eval.csv")
    step_model = _wrap(model, loss_at, shard, device)

    def checkpoint(path: Path, step: int) -> None:
        if not main:
            return
        metrics = dict(last_metrics)
        if best_value is not None:
            metrics["best"] = best_value
        extra = None if ema is None else {"train_model": model.state_dict(),
                                          "ema_updates": int(ema.n_averaged)}
        save_checkpoint(path, task=task, config=config, model=served, optimizer=optimizer,
                        scheduler=scheduler, step=step, metrics=metrics, extra=extra)

    def run_evaluation(step: int) -> None:
        """Rank 0 evaluates (the others go on to the next step and wait for it there)."""
        nonlocal best_value, last_metrics
        if not main:
            return
        saved = capture_rng_state()
        served.eval()
        with torch.no_grad():
            metrics = {k: float(v) for k, v in evaluate(served).items()}
        served.train()
        restore_rng_state(saved)
        last_metrics = metrics
        eval_log.write({"step": step, **metrics})
        if best_key is not None:
            if best_key not in metrics:
                raise RoadsightError(f"best_key {best_key!r} not among evaluation metrics "
                                     f"{sorted(metrics)}")
            if _improved(metrics[best_key], best_value, best_mode):
                best_value = metrics[best_key]
                checkpoint(best_path, step)

    model.train()
    halt_at = int(os.environ.get(HALT_AFTER_STEP, 0))
    t0 = time.perf_counter()
    steps = range(start + 1, loop.steps + 1)
    bar = tqdm(total=loop.steps, initial=start, desc=f"train {task}",
               disable=not progress or not main, dynamic_ncols=True, leave=False)
    for step, batch in zip(steps, step_batches(batch_at, steps, shard, workers=speed.workers,
                                               pin_memory=speed.pin_memory), strict=True):
        with torch.autocast(device.type, dtype=speed.amp_dtype, enabled=speed.amp), \
                distributed.counting_globally():
            losses = step_model(batch)
        total = losses["loss"]
        # The terms averaged over ranks: the loss of the global batch, the same on every rank,
        # so a divergence stops every rank at the same step.
        terms = dict(zip(losses, distributed.mean_over_ranks(torch.stack(
            [torch.as_tensor(v).detach().float().reshape(()).to(device)
             for v in losses.values()])).tolist(), strict=True))
        if not math.isfinite(terms["loss"]):
            bar.close()
            raise TrainingDiverged(f"loss is {terms['loss']} at step {step}; stopped. The last "
                                   f"good checkpoint is {last_path}")
        optimizer.zero_grad(set_to_none=True)
        scaler.scale(total).backward()
        if loop.grad_clip is not None:
            scaler.unscale_(optimizer)
            torch.nn.utils.clip_grad_norm_(model.parameters(), loop.grad_clip)
        scaler.step(optimizer)
        scaler.update()
        if scheduler is not None:
            scheduler.step()
        if ema is not None:
            ema.update_parameters(model)
        bar.update()
        if main and (step % loop.log_every == 0 or step == loop.steps):
            lr = optimizer.param_groups[0]["lr"]
            train_log.write({"step": step, "lr": float(lr), **terms,
                             "seconds": round(time.perf_counter() - t0, 3)})
            bar.set_postfix(loss=f"{terms['loss']:.4f}")
        if evaluate is not None and loop.eval_every and step % loop.eval_every == 0 \
                and step != loop.steps:
            run_evaluation(step)
        if step % loop.checkpoint_every == 0 and step != loop.steps:
            checkpoint(last_path, step)
        if step == halt_at and main:
            _halt(run_dir, step)
    bar.close()
    if evaluate is not None and loop.steps > start:
        run_evaluation(loop.steps)
    if loop.steps > start or not last_path.exists():
        checkpoint(last_path, loop.steps)
    distributed.barrier()  # the run folder is complete before any rank returns
    return FitResult(step=loop.steps, last_metrics=last_metrics, last_path=last_path,
                     best_path=best_path if best_path.exists() else None)


def _loss_module(model: Any, loss_at: Callable[[Any, Any], dict[str, Any]]) -> Any:
    """``loss_at(model, batch)`` as one module call, so that ``DistributedDataParallel``
    sees the whole training forward of any task (whatever methods of the model it calls)."""
    import torch

    class LossOf(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.model = model

        def forward(self, batch: Any) -> dict[str, Any]:
            return loss_at(self.model, batch)

    return LossOf()


def _wrap(model: Any, loss_at: Callable[[Any, Any], dict[str, Any]], shard: Any,
          device: Any) -> Callable[[Any], dict[str, Any]]:
    """The training forward ``batch -> losses``: plain in one process, DDP under torchrun."""
    if shard.world == 1:
        return lambda batch: loss_at(model, batch)
    import torch

    distributed.synchronise_batch_norm(model, device)
    # static_graph: the same parameters take part in every step, and DDP learns once which
    # ones never get a gradient (frozen or unused taps) instead of searching every step.
    return torch.nn.parallel.DistributedDataParallel(
        _loss_module(model, loss_at), device_ids=[device] if device.type == "cuda" else None,
        static_graph=True)


def _halt(run_dir: Path, step: int) -> None:
    """The ``HALT_AFTER_STEP`` hook: say where the run stopped, then wait to be killed."""
    atomic_write_text(run_dir / "halted", f"{step}\n")
    while True:
        time.sleep(3600)
