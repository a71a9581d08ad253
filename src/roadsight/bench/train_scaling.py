"""``roadsight bench train``: data-parallel scaling of ``detect train`` on this machine.

Runs the same recipe (same global batch, so the same global batches and weights) once per
process count, each process on a fixed number of threads, as real CLI subprocesses (under
``torchrun`` for more than one process), and reads the training loop's own clock from the
run's ``metrics.csv``: the seconds between the first logged step after warm-up and the last,
so start-up (imports, process group, data k-means) is not counted. CPU seconds per step come
from ``getrusage`` of the process tree, as the difference between that run and a run of the
warm-up steps alone (so start-up cancels): on a machine shared with other work, wall clock
measures the scheduler's share as much as the code, while CPU per step does not; the ideal
speed-up on idle cores is ``processes x (CPU/step of 1) / (CPU/step of N)``.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from roadsight.core.errors import RoadsightError


@dataclasses.dataclass
class ScalingRow:
    """One process count: loop seconds per step, CPU seconds per step, whole-run wall."""

    processes: int
    threads: int
    step_seconds: float
    images_per_second: float
    cpu_step_seconds: float
    wall_seconds: float


def _loop_seconds_per_step(metrics: Path, warmup: int) -> float:
    with metrics.open(newline="", encoding="utf-8") as handle:
        rows = [(int(r["step"]), float(r["seconds"])) for r in csv.DictReader(handle)]
    timed = [r for r in rows if r[0] >= warmup]
    if len(timed) < 2:
        raise RoadsightError(f"{metrics}: fewer than two logged steps after the warm-up")
    (s0, t0), (s1, t1) = timed[0], timed[-1]
    return (t1 - t0) / (s1 - s0)


def _command(processes: int, argv: list[str]) -> list[str]:
    if processes == 1:
        return [sys.executable, "-m", "roadsight", *argv]
    return [sys.executable, "-m", "torch.distributed.run", "--standalone",
            f"--nproc_per_node={processes}", "-m", "roadsight", *argv]


def _train(processes: int, threads: int, argv: list[str], out: Path) -> tuple[float, float]:
    """Wall and CPU seconds (user + system, the whole process tree) of one training run."""
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads),
           "PYTHONWARNINGS": "ignore"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(_command(processes, [*argv, "--out", str(out)]), env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RoadsightError(f"training with {processes} process(es) failed: {tail}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def measure(work: Path, processes: int, threads: int, argv: list[str], steps: int,
            batch_size: int, warmup: int) -> ScalingRow:
    """Train with ``processes`` x ``threads`` for the warm-up steps, then for ``steps``."""
    _, cpu_short = _train(processes, threads, [*argv, "--steps", str(warmup)],
                          work / f"p{processes}-warmup")
    out = work / f"p{processes}"
    wall, cpu = _train(processes, threads, [*argv, "--steps", str(steps)], out)
    per_step = _loop_seconds_per_step(out / "metrics.csv", warmup)
    return ScalingRow(processes, threads, per_step, batch_size / per_step,
                      (cpu - cpu_short) / (steps - warmup), wall)


def benchmark(*, preset: str, input_size: tuple[int, int], steps: int, batch_size: int,
              processes: list[int], threads: int, frames: int, seed: int,
              data: Path | None = None) -> tuple[list[ScalingRow], tuple[float, float]]:
    """Rows per process count and the 1-minute load average before and after."""
    from roadsight.synth.object_set import write_object_set

    warmup = max(2, steps // 4)
    argv = ["detect", "train", "--config", preset, "--batch-size",
            str(batch_size), "--weights", "none", "--device", "cpu", "--seed", str(seed),
            f"model.input_size=[{input_size[0]},{input_size[1]}]", "loop.log_every=1",
            "loop.eval_every=0", "data.val_max_frames=1", f"loop.checkpoint_every={steps}"]
    argv += ["--data", str(data)] if data is not None else []
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="roadsight-bench-train-") as folder:
        work = Path(folder)
        if data is None:
            write_object_set(work / "kitti", frames, seed)
            argv += ["--data", str(work / "kitti")]
        rows = [measure(work, n, threads, argv, steps, batch_size, warmup) for n in processes]
    return rows, (load_before, os.getloadavg()[0])


def table(rows: list[ScalingRow], load: tuple[float, float]) -> str:
    """The rows as text: wall-clock speed-up over the first row, and the speed-up its CPU time
    per step allows on idle cores."""
    base = rows[0]
    lines = [f"{'processes x threads':>20} {'s/step':>7} {'images/s':>9} {'speed-up':>9} "
             f"{'CPU s/step':>11} {'CPU-bound speed-up':>19} {'run wall s':>11}"]
    for r in rows:
        ideal = r.processes / base.processes * base.cpu_step_seconds / r.cpu_step_seconds
        lines.append(f"{f'{r.processes} x {r.threads}':>20} {r.step_seconds:7.3f} "
                     f"{r.images_per_second:9.2f} {base.step_seconds / r.step_seconds:8.2f}x "
                     f"{r.cpu_step_seconds:11.3f} {ideal:18.2f}x {r.wall_seconds:11.1f}")
    lines.append(f"s/step: the training loop's own clock after warm-up (metrics.csv). CPU s/step: "
                 f"all processes, start-up cancelled; CPU-bound speed-up: processes x CPU/step "
                 f"ratio, what idle cores would give. {os.cpu_count()} CPUs, load average "
                 f"{load[0]:.2f} before, {load[1]:.2f} after.")
    return "\n".join(lines)
