from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

from roadsight.core.checkpoint import load_checkpoint

SCRIPT = Path(__file__).with_name("toy_training.py")
STEPS = 30


def _train(run_dir: Path, resume: bool = False) -> None:
    args = [sys.executable, str(SCRIPT), str(run_dir), str(STEPS)] + (["resume"] if resume else [])
    subprocess.run(args, check=True, timeout=120)


def test_sigkilled_training_resumes_to_identical_weights(tmp_path):
    _train(tmp_path / "straight")
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, str(SCRIPT), str(killed), str(STEPS)])
    last = killed / "checkpoints" / "last.pt"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (last.exists() and
                                               load_checkpoint(last)["step"] >= 6):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    stopped_at = load_checkpoint(last)["step"]
    assert 6 <= stopped_at < STEPS, "the run must have been killed mid-way"
    for checkpoint in last.parent.glob("*.pt"):  # whatever was on disk loads: never half-written
        load_checkpoint(checkpoint)
    _train(killed, resume=True)
    a = load_checkpoint(tmp_path / "straight" / "checkpoints" / "last.pt")["model"]
    b = load_checkpoint(last)["model"]
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
