"""Speed of the KITTI 2D evaluator on a KITTI-val-sized set, against the C++ devkit's time.

The official devkit (``evaluate_object.cpp``) is not installed here, so its time is the
reference figure the issue gives for this machine (about 0.4 s for such a set), not a
measurement. We time the Python API call (best of N, files read included) and the whole
command line (a fresh ``python -m roadsight eval kitti-object``, interpreter start included).
"""

from __future__ import annotations

import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from roadsight.bench.eval_synthetic import KITTI_VAL_FRAMES, write_eval_set
from roadsight.core.errors import RoadsightError

DEVKIT_REFERENCE_S = 0.4  # the figure for the C++ devkit on this machine
API_TARGET_S = DEVKIT_REFERENCE_S
CLI_TARGET_S = 2 * DEVKIT_REFERENCE_S


@dataclass(frozen=True)
class EvalSpeed:
    """Timings in seconds, one entry per repeat; the report quotes the best of each."""

    n_frames: int
    n_objects: int
    n_detections: int
    api_s: list[float]
    cli_s: list[float]
    api_cpu_s: list[float]  # CPU time of the same runs: less sensitive to a busy machine
    cli_cpu_s: list[float]
    read_cpu_s: list[float]  # CPU time of reading the label and result files alone
    map_r40: float

    @property
    def api_best(self) -> float:
        return min(self.api_s)

    @property
    def cli_best(self) -> float:
        return min(self.cli_s)

    def report(self) -> str:
        """The printable result: times, ratios to the devkit reference, the machine."""
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        lines = [
            f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
            f"load average {load:.2f}, Python {platform.python_version()}",
            f"set: {self.n_frames} frames, {self.n_objects} GT objects (DontCare included), "
            f"{self.n_detections} detections (synthetic, KITTI-val-sized)",
            f"API  evaluate_kitti_object (files read included): best {self.api_best:.3f} s of "
            f"{len(self.api_s)} ({_times(self.api_s)}); CPU time best "
            f"{min(self.api_cpu_s):.3f} s (reading the files: {min(self.read_cpu_s):.3f} s of it)",
            f"CLI  python -m roadsight eval kitti-object (interpreter start included): best "
            f"{self.cli_best:.3f} s of {len(self.cli_s)} ({_times(self.cli_s)}); CPU time "
            f"best {min(self.cli_cpu_s):.3f} s",
            f"C++ devkit: {DEVKIT_REFERENCE_S:.1f} s (reference figure from the issue; the "
            "devkit itself is not installed here, so it is not measured)",
            f"ratio API / devkit {self.api_best / DEVKIT_REFERENCE_S:.2f} (target <= 1), "
            f"CLI / devkit {self.cli_best / DEVKIT_REFERENCE_S:.2f} (target <= 2)",
            f"targets: API <= {API_TARGET_S:.1f} s {_verdict(self.api_best, API_TARGET_S)}, "
            f"CLI <= {CLI_TARGET_S:.1f} s {_verdict(self.cli_best, CLI_TARGET_S)}",
            f"(mAP|R40 of the synthetic set: {self.map_r40:.2f})",
        ]
        return "\n".join(lines)


def _times(values: list[float]) -> str:
    return ", ".join(f"{t:.3f}" for t in values)


def _verdict(seconds: float, target: float) -> str:
    return "met" if seconds <= target else "MISSED"


def _time_api(label_dir: Path, result_dir: Path,
              repeats: int) -> tuple[list[float], list[float], float]:
    from roadsight.metrics.kitti_object import evaluate_kitti_object

    wall, cpu, result = [], [], None
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = evaluate_kitti_object(label_dir, result_dir)
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return wall, cpu, result.map_r40


def _time_reading(label_dir: Path, result_dir: Path, repeats: int) -> list[float]:
    from roadsight.formats.kitti_object import read_labels_stacked, read_results_stacked

    labels = sorted(str(p) for p in label_dir.glob("*.txt"))
    results = sorted(str(p) for p in result_dir.glob("*.txt"))
    times = []
    for _ in range(repeats):
        start = time.process_time()
        read_labels_stacked(labels)
        read_results_stacked(results)
        times.append(time.process_time() - start)
    return times


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _time_cli(label_dir: Path, result_dir: Path, repeats: int) -> tuple[list[float], list[float]]:
    command = [sys.executable, "-m", "roadsight", "eval", "kitti-object", "--gt",
               str(label_dir), "--det", str(result_dir)]
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), _children_cpu()
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        wall.append(time.perf_counter() - start)
        cpu.append(_children_cpu() - start_cpu)
        if done.returncode != 0:
            raise RoadsightError(f"the evaluation command failed: {done.stderr.strip()}")
    return wall, cpu


def measure_eval_speed(n_frames: int = KITTI_VAL_FRAMES, repeats: int = 3, seed: int = 0,
                       work_dir: Path | None = None) -> EvalSpeed:
    """Make the synthetic set in a temporary folder and time the API and the CLI on it."""
    with tempfile.TemporaryDirectory(prefix="roadsight-bench-eval-", dir=work_dir) as tmp:
        label_dir, result_dir, n_gt, n_det = write_eval_set(Path(tmp), n_frames, seed=seed)
        api, api_cpu, map_r40 = _time_api(label_dir, result_dir, repeats)
        cli, cli_cpu = _time_cli(label_dir, result_dir, repeats)
        read = _time_reading(label_dir, result_dir, repeats)
    return EvalSpeed(n_frames, n_gt, n_det, api, cli, api_cpu, cli_cpu, read, map_r40)
