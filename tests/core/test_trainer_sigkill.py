from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.trainer import HALT_AFTER_STEP

SCRIPT = Path(__file__).with_name("toy_training.py")
STEPS = 30


def _train(run_dir: Path, resume: bool = False) -> None:
    args = [sys.executable, str(SCRIPT), str(run_dir), str(STEPS)] + (["resume"] if resume else [])
    subprocess.run(args, check=True, timeout=120)


def test_sigkilled_training_resumes_to_identical_weights(tmp_path):
    _train(tmp_path / "straight")
    killed = tmp_path / "killed"
    # The trainer's test hook parks the run after step 6 (a checkpoint step): a kill by
    # design, not a race with the clock on a loaded machine.
    proc = subprocess.Popen([sys.executable, str(SCRIPT), str(killed), str(STEPS)],
                            env={**os.environ, HALT_AFTER_STEP: "6"})
    last = killed / "checkpoints" / "last.pt"
    deadline = time.monotonic() + 60
    while not (killed / "halted").exists():
        assert proc.poll() is None and time.monotonic() < deadline, "never reached step 6"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    stopped_at = load_checkpoint(last)["step"]
    assert stopped_at == 6 < STEPS, "the run must have been killed mid-way"
    for checkpoint in last.parent.glob("*.pt"):  # whatever was on disk loads: never half-written
        load_checkpoint(checkpoint)
    _train(killed, resume=True)
    a = load_checkpoint(tmp_path / "straight" / "checkpoints" / "last.pt")["model"]
    b = load_checkpoint(last)["model"]
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
