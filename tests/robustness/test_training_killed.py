"""Training survives SIGKILL: ``detect train`` and ``drive train`` processes killed mid-run and
continued with ``--resume`` end with exactly the weights of an uninterrupted run (same seed),
and every checkpoint on disk at the moment of the kill loads.

Slow (three training processes each), so excluded from the default run: ``make test-slow``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.trainer import HALT_AFTER_STEP

# The trainer's test hook (core.trainer.HALT_AFTER_STEP) parks the run after this step's
# checkpoint, so the kill lands mid-run by design, however loaded the machine is.
DRIVE_STEPS, DETECT_STEPS = 24, 12
KILL_AFTER_STEP = 6
# One thread per process: the machine's two cores are shared with the other runs.
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}


def _drive_argv(data: Path, run: Path) -> list[str]:
    return ["drive", "train", "--data", str(data), "--out", str(run), "--steps", str(DRIVE_STEPS),
            "--arch", "l2fb", "--feedback", "pre", "--seed", "5", "--threads", "1", "--quiet",
            "--set", "sequences.sequences=2", "--set", "sequences.frames=5",
            "--set", "model.hidden=8", "--set", "loop.checkpoint_every=2"]


def _roadsight(argv: list[str]) -> list[str]:
    return [sys.executable, "-m", "roadsight", *argv]


def _assert_kill_and_resume_match(argv_for: Callable[[Path, Path], list[str]], data: Path,
                                  steps: int, tmp_path: Path) -> None:
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    subprocess.run(_roadsight(argv_for(data, straight)), check=True, timeout=600, env=ENV,
                   capture_output=True)
    process = subprocess.Popen(_roadsight(argv_for(data, killed)),
                               env={**ENV, HALT_AFTER_STEP: str(KILL_AFTER_STEP)},
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    last = killed / "checkpoints" / "last.pt"
    deadline = time.monotonic() + 300
    try:
        while not (killed / "halted").exists():
            assert process.poll() is None, process.stderr.read().decode()[-3000:]
            assert time.monotonic() < deadline, "the run never reached the halt step"
            time.sleep(0.05)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
        process.stderr.close()
    stopped_at = load_checkpoint(last)["step"]
    assert stopped_at == KILL_AFTER_STEP < steps, "the run must have been killed mid-way"
    for checkpoint in last.parent.glob("*.pt"):  # never half-written: every one loads
        load_checkpoint(checkpoint)
    subprocess.run(_roadsight([*argv_for(data, killed), "--resume"]), check=True, timeout=600,
                   env=ENV, capture_output=True)
    a = load_checkpoint(straight / "checkpoints" / "last.pt")
    b = load_checkpoint(last)
    assert a["step"] == b["step"] == steps
    assert a["model"].keys() == b["model"].keys()
    for key, value in a["model"].items():
        assert (value == b["model"][key]).all(), f"{key} differs after kill and resume"


@pytest.mark.slow
def test_sigkilled_detect_train_resumes_to_identical_weights(
        training_root: Path, tiny_detector: list[str], tmp_path: Path) -> None:
    def detect_argv(data: Path, run: Path) -> list[str]:
        return ["detect", "train", "--data", str(data), "--out", str(run), "--steps",
                str(DETECT_STEPS), "--batch-size", "2", "--weights", "none", "--device", "cpu",
                "--seed", "5", *tiny_detector, "loop.checkpoint_every=3", "loop.log_every=3"]

    _assert_kill_and_resume_match(detect_argv, training_root, DETECT_STEPS, tmp_path)


@pytest.mark.slow
def test_sigkilled_drive_train_resumes_to_identical_weights(driving_log: Path,
                                                          tmp_path: Path) -> None:
    _assert_kill_and_resume_match(_drive_argv, driving_log, DRIVE_STEPS, tmp_path)
