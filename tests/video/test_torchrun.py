"""``video train`` under torchrun (2 CPU processes, gloo): the run lands on the 1-process
weights, and its checkpoint loads and evaluates."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from roadsight.core.checkpoint import load_checkpoint

ENV_KEYS = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}


def _video(argv: list[str], processes: int) -> str:
    launcher = ([sys.executable, "-m", "torch.distributed.run", "--standalone",
                 f"--nproc_per_node={processes}"] if processes > 1 else [sys.executable])
    done = subprocess.run([*launcher, "-m", "roadsight", *argv], capture_output=True,
                          text=True, timeout=300, env={**os.environ, **ENV_KEYS})
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


@pytest.mark.slow
@pytest.mark.parametrize("cache", ["true", "false"])
def test_two_process_video_run_matches_one_and_evaluates(
        tmp_path: Path, tiny_detector_checkpoint: Path, tiny_tracking: Path, cache: str) -> None:
    def argv(name: str) -> list[str]:
        return ["video", "train", "--detector", str(tiny_detector_checkpoint), "--data",
                str(tiny_tracking), "--config", "fd", "--steps", "2", "--device", "cpu",
                "--out", str(tmp_path / name), "data.clip_length=2", "optim.batch_size=2",
                "loop.eval_every=0", "model.top_k=16", "model.hidden=16",
                "model.feature_dim=8", f"data.cache_candidates={cache}"]

    _video(argv("one"), 1)
    _video(argv("two"), 2)
    a = load_checkpoint(tmp_path / "one/checkpoints/last.pt")["model"]
    b = load_checkpoint(tmp_path / "two/checkpoints/last.pt")["model"]
    assert max(float((a[k].double() - b[k].double()).abs().max()) for k in a
               if a[k].is_floating_point()) <= 1e-4
    scores = _video(["video", "val", "--detector", str(tiny_detector_checkpoint), "--model",
                     str(tmp_path / "two/checkpoints/last.pt"), "--data", str(tiny_tracking)],
                    1)
    assert "FD" in scores and "mAP" in scores
