"""``roadsight bench train``: data-parallel scaling of ``detect train`` on this machine.

Runs the same recipe (same global batch, so the same global batches and weights) once per
process count, each process on a fixed number of threads, as real CLI subprocesses (under
``torchrun`` for more than one process), and reads the training loop's own clock from the
run's ``metrics.csv``: the seconds between the first logged step after warm-up and the last,
so start-up (imports, process group, data k-means) is not counted. The CPU time of the whole
process tree is reported beside it (from ``getrusage`` of the children), which other load on a
shared machine distorts least.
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
    """One process count: loop seconds per step, wall and CPU seconds of the whole run."""

    processes: int
    threads: int
    step_seconds: float
    images_per_second: float
    wall_seconds: float
    cpu_seconds: float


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


def measure(data: Path, work: Path, processes: int, threads: int, argv: list[str],
            batch_size: int, warmup: int) -> ScalingRow:
    """Train once with ``processes`` x ``threads`` and time it."""
    out = work / f"p{processes}"
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads),
           "PYTHONWARNINGS": "ignore"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(_command(processes, [*argv, "--data", str(data), "--out", str(out)]),
                          env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RoadsightError(f"training with {processes} process(es) failed: {tail}")
    per_step = _loop_seconds_per_step(out / "metrics.csv", warmup)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return ScalingRow(processes, threads, per_step, batch_size / per_step, wall, cpu)


def benchmark(*, preset: str, input_size: tuple[int, int], steps: int, batch_size: int,
              processes: list[int], threads: int, frames: int, seed: int,
              data: Path | None = None) -> tuple[list[ScalingRow], tuple[float, float]]:
    """Rows per process count and the 1-minute load average before and after."""
    from roadsight.synth.object_set import write_object_set

    warmup = max(2, steps // 4)
    argv = ["detect", "train", "--config", preset, "--steps", str(steps), "--batch-size",
            str(batch_size), "--weights", "none", "--device", "cpu", "--seed", str(seed),
            f"model.input_size=[{input_size[0]},{input_size[1]}]", "loop.log_every=1",
            "loop.eval_every=0", "data.val_max_frames=1", f"loop.checkpoint_every={steps}"]
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="roadsight-bench-train-") as folder:
        work = Path(folder)
        if data is None:
            data = work / "kitti"
            write_object_set(data, frames, seed)
        rows = [measure(data, work, n, threads, argv, batch_size, warmup) for n in processes]
    return rows, (load_before, os.getloadavg()[0])


def table(rows: list[ScalingRow], load: tuple[float, float]) -> str:
    """The rows as text, with the speed-up over the first row."""
    base = rows[0]
    lines = [f"{'processes x threads':>20} {'s/step':>8} {'images/s':>9} {'speed-up':>9} "
             f"{'wall s':>8} {'CPU s':>8}"]
    for r in rows:
        lines.append(f"{f'{r.processes} x {r.threads}':>20} {r.step_seconds:8.3f} "
                     f"{r.images_per_second:9.2f} {base.step_seconds / r.step_seconds:8.2f}x "
                     f"{r.wall_seconds:8.1f} {r.cpu_seconds:8.1f}")
    lines.append(f"s/step: the training loop's own clock after warm-up (metrics.csv); wall and "
                 f"CPU: the whole run with start-up. {os.cpu_count()} CPUs, load average "
                 f"{load[0]:.2f} before, {load[1]:.2f} after.")
    return "\n".join(lines)
