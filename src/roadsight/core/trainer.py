"""The one training loop every task shares: steps, checkpoints, exact resume, NaN stop, logs.

Each task keeps its own plain step code (``batch_at`` and ``loss_at``); this file only does
what would otherwise be copied between them. Exact resume rests on two rules:
1. the batch of step ``s`` is a pure function of ``(seed, s)`` — ``batch_at(s)`` — so a
   resumed run sees the same data in the same order without replaying a sampler;
2. everything else that is random (dropout, ...) draws from the global generators, whose state
   is saved in every checkpoint and restored on resume.
Evaluation runs between steps with the generators saved and restored around it, so evaluating
more or less often never changes the weights.
"""

from __future__ import annotations

import csv
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from roadsight.core.atomic import atomic_write_text
from roadsight.core.checkpoint import load_checkpoint, save_checkpoint
from roadsight.core.errors import RoadsightError, TrainingDiverged


@dataclasses.dataclass
class LoopConfig:
    """How long to train and how often to log, evaluate and checkpoint."""

    steps: int = 1000
    log_every: int = 10
    checkpoint_every: int = 100
    eval_every: int = 0  # 0: evaluate only once, at the end
    amp: bool = False  # float16 autocast on CUDA, bfloat16 on CPU
    # NHWC weights: oneDNN's CPU convolution, BatchNorm and max-pooling kernels are faster in
    # this layout (SqueezeNet trunk forward + backward, 8 x 1248x384, one thread: 5.4 s ->
    # 4.3 s in float32, 2.0 s with bfloat16 autocast). Values are unchanged; only speed.
    channels_last: bool = False
    grad_clip: float | None = None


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
        config: dict[str, Any], loop: LoopConfig, batch_at: Callable[[int], Any],
        loss_at: Callable[[Any, Any], dict[str, Any]],
        evaluate: Callable[[Any], dict[str, float]] | None = None, best_key: str | None = None,
        best_mode: str = "max", resume: bool = False, device: Any = "cpu",
        progress: bool = True) -> FitResult:
    """Train ``model`` for ``loop.steps`` optimizer steps (step numbers 1..steps).

    ``batch_at(step)`` returns the batch of that step (a pure function of the seed and step);
    ``loss_at(model, batch)`` returns a dict of scalar tensors with the total under ``"loss"``.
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
    if loop.channels_last:
        model.to(device, memory_format=torch.channels_last)
    else:
        model.to(device)
    device_type = torch.device(device).type
    use_scaler = loop.amp and device_type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=use_scaler)
    amp_dtype = torch.float16 if device_type == "cuda" else torch.bfloat16

    start, best_value, last_metrics = 0, None, {}
    if resume:
        if not last_path.exists():
            raise RoadsightError(f"{last_path}: nothing to resume (no last checkpoint)")
        state = load_checkpoint(last_path, task)
        model.load_state_dict(state["model"])
        if state["optimizer"] is not None:
            optimizer.load_state_dict(state["optimizer"])
        if scheduler is not None and state["scheduler"] is not None:
            scheduler.load_state_dict(state["scheduler"])
        start = state["step"]
        last_metrics = dict(state["metrics"])
        best_value = last_metrics.get("best")
        restore_rng_state(state["rng"])
        _truncate_csv(run_dir / "metrics.csv", start)
        _truncate_csv(run_dir / "eval.csv", start)
    else:
        if last_path.exists():
            raise RoadsightError(f"{run_dir}: a run already exists there; pass --resume to "
                                 f"continue it or choose another --name")
        run_dir.mkdir(parents=True, exist_ok=True)
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    import yaml

    atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(config, sort_keys=False))
    train_log, eval_log = _CsvLog(run_dir / "metrics.csv"), _CsvLog(run_dir / "eval.csv")

    def checkpoint(path: Path, step: int) -> None:
        metrics = dict(last_metrics)
        if best_value is not None:
            metrics["best"] = best_value
        save_checkpoint(path, task=task, config=config, model=model, optimizer=optimizer,
                        scheduler=scheduler, step=step, metrics=metrics)

    def run_evaluation(step: int) -> None:
        nonlocal best_value, last_metrics
        saved = capture_rng_state()
        model.eval()
        with torch.no_grad():
            metrics = {k: float(v) for k, v in evaluate(model).items()}
        model.train()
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
    t0 = time.perf_counter()
    bar = tqdm(range(start + 1, loop.steps + 1), initial=start, total=loop.steps,
               desc=f"train {task}", disable=not progress, dynamic_ncols=True, leave=False)
    for step in bar:
        batch = batch_at(step)
        with torch.autocast(device_type, dtype=amp_dtype, enabled=loop.amp):
            losses = loss_at(model, batch)
        total = losses["loss"]
        if not torch.isfinite(total.detach()).all():
            bar.close()
            raise TrainingDiverged(f"loss is {total.item()} at step {step}; stopped. The last "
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
        if step % loop.log_every == 0 or step == loop.steps:
            terms = {k: float(v.detach()) for k, v in losses.items()}
            lr = optimizer.param_groups[0]["lr"]
            train_log.write({"step": step, "lr": float(lr), **terms,
                             "seconds": round(time.perf_counter() - t0, 3)})
            bar.set_postfix(loss=f"{terms['loss']:.4f}")
        if evaluate is not None and loop.eval_every and step % loop.eval_every == 0 \
                and step != loop.steps:
            run_evaluation(step)
        if step % loop.checkpoint_every == 0 and step != loop.steps:
            checkpoint(last_path, step)
    bar.close()
    if evaluate is not None and loop.steps > start:
        run_evaluation(loop.steps)
    if loop.steps > start or not last_path.exists():
        checkpoint(last_path, loop.steps)
    return FitResult(step=loop.steps, last_metrics=last_metrics, last_path=last_path,
                     best_path=best_path if best_path.exists() else None)
