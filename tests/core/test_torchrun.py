"""Data-parallel training under torchrun on CPU (gloo): 2 processes land on the weights of 1.

Each test launches the real CLI with ``python -m torch.distributed.run`` (what the
``torchrun`` script runs), tiny data and a tiny model, one thread per process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.trainer import HALT_AFTER_STEP
from roadsight.formats.kitti_object import ObjectLabels, write_image, write_labels, write_split

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
# SqueezeNet cut at fire5 with BatchNorm and the preset's head dropout: both must be computed
# over the global batch for the two runs to agree.
TINY_DETECTOR = ["--weights", "none", "--device", "cpu", "--seed", "5", "--lr", "0.001",
                 "model.backbone.taps=[fire5]", "model.backbone.batch_norm=true",
                 "model.head_dropout=0.5", "model.input_size=[96,48]", "model.classes=[Car]",
                 "model.anchors=[[15,12],[25,18],[35,25]]", "loop.eval_every=0",
                 "data.val_max_frames=1"]


def _kitti(root: Path) -> Path:
    """Eight frames of one to three red boxes on grey, every frame in the train split: the
    ranks' halves of a batch hold different numbers of positive anchors."""
    rng = np.random.default_rng(0)
    ids = [f"{i:06d}" for i in range(8)]
    for i, fid in enumerate(ids):
        rgb = np.full((96, 192, 3), 110, np.uint8)
        rows = []
        for k in range(1 + (i * 5) % 3):
            x, y = int(rng.integers(0, 150)), int(rng.integers(10, 60))
            w, h = int(rng.integers(20, 40)), int(rng.integers(16, 30))
            rgb[y:y + h, x:x + w] = (220, 30 + 60 * k, 30)
            rows.append(("Car", 0.0, 0, -10, x, y, x + w - 1, y + h - 1, -1, -1, -1, -1000,
                         -1000, -1000, -10))
        write_image(root / "training" / "image_2" / f"{fid}.png", rgb)
        write_labels(root / "training" / "label_2" / f"{fid}.txt", ObjectLabels.from_rows(rows))
    write_split(root / "ImageSets" / "train.txt", ids)
    write_split(root / "ImageSets" / "val.txt", ids[:2])
    return root


def roadsight(argv: list[str], processes: int = 1) -> list[str]:
    """The command line of ``roadsight ARGV``, under torchrun when ``processes`` > 1."""
    if processes == 1:
        return [sys.executable, "-m", "roadsight", *argv]
    return [sys.executable, "-m", "torch.distributed.run", "--standalone",
            f"--nproc_per_node={processes}", "-m", "roadsight", *argv]


def run(argv: list[str], processes: int = 1, env: dict[str, str] = ENV) -> str:
    done = subprocess.run(roadsight(argv, processes), env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def max_weight_difference(a: Path, b: Path) -> float:
    wa, wb = load_checkpoint(a)["model"], load_checkpoint(b)["model"]
    assert wa.keys() == wb.keys()
    return max(float((wa[k].double() - wb[k].double()).abs().max()) for k in wa
               if wa[k].is_floating_point())


def kill_at_halt(argv: list[str], processes: int, run_dir: Path, step: int) -> None:
    """Start ``argv``, wait for the trainer's halt file after ``step``, SIGKILL everything."""
    process = subprocess.Popen(roadsight(argv, processes), env={**ENV, HALT_AFTER_STEP: str(step)},
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               start_new_session=True)  # one group: torchrun and its workers
    deadline = time.monotonic() + 300
    try:
        while not (run_dir / "halted").exists():
            assert process.poll() is None, process.stderr.read().decode()[-3000:]
            assert time.monotonic() < deadline, "the run never reached the halt step"
            time.sleep(0.05)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        process.stderr.close()
        _kill_workers_of(run_dir)


def _kill_workers_of(run_dir: Path) -> None:
    """SIGKILL every process whose command line names ``run_dir``.

    torchrun can start its workers in sessions of their own, so killing its process group
    leaves them sleeping at the halt file (seen: orphaned ranks holding 1 GB each for hours).
    """
    needle = str(run_dir).encode()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            if needle in (proc / "cmdline").read_bytes():
                os.kill(int(proc.name), signal.SIGKILL)
        except (OSError, ProcessLookupError):
            continue  # gone already, or not ours to read


def test_two_processes_land_on_the_weights_of_one(tmp_path: Path) -> None:
    data = _kitti(tmp_path / "kitti")
    argv = ["detect", "train", "--data", str(data), "--steps", "3", "--batch-size", "4",
            *TINY_DETECTOR]
    run([*argv, "--out", str(tmp_path / "one")])
    out = run([*argv, "--out", str(tmp_path / "two")], processes=2)
    assert out.count("run: ") == 1  # rank 0 alone reports
    difference = max_weight_difference(tmp_path / "one/checkpoints/last.pt",
                                       tmp_path / "two/checkpoints/last.pt")
    assert difference <= 1e-4
    assert yaml.safe_load((tmp_path / "two/config.yaml").read_text())["world_size"] == 2
    assert yaml.safe_load((tmp_path / "one/config.yaml").read_text())["world_size"] == 1
    one = (tmp_path / "one/metrics.csv").read_text().splitlines()
    two = (tmp_path / "two/metrics.csv").read_text().splitlines()
    assert len(two) == len(one) == 2  # one header and one row, written once
    assert sorted(p.name for p in (tmp_path / "two").iterdir()) == \
        sorted(p.name for p in (tmp_path / "one").iterdir())


@pytest.mark.slow  # a whole torchrun launch for one refusal (Shard's unit test is fast)
def test_batch_size_must_split_evenly_across_processes(tmp_path: Path) -> None:
    data = _kitti(tmp_path / "kitti")
    done = subprocess.run(roadsight(["detect", "train", "--data", str(data), "--steps", "1",
                                     "--batch-size", "3", "--out", str(tmp_path / "r"),
                                     *TINY_DETECTOR], 2),
                          env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    assert "batch size 3 is not a multiple of the 2 processes" in done.stderr


def _drive_argv(log: Path, run_dir: Path, steps: int) -> list[str]:
    return ["drive", "train", "--data", str(log), "--out", str(run_dir), "--steps", str(steps),
            "--arch", "l2fb", "--feedback", "pre", "--seed", "5", "--threads", "1", "--quiet",
            "--set", "sequences.sequences=2", "--set", "sequences.frames=5",
            "--set", "model.hidden=8", "--set", "loop.checkpoint_every=2"]


@pytest.mark.slow
def test_killed_two_process_drive_run_resumes_on_one_to_the_same_weights(
        tmp_path: Path, write_bar_log) -> None:
    log = write_bar_log(tmp_path / "log", 40)
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    run(_drive_argv(log, straight, 8))
    kill_at_halt(_drive_argv(log, killed, 8), 2, killed, step=4)
    assert load_checkpoint(killed / "checkpoints/last.pt")["step"] == 4
    # resumed with a different world size: the global batch, and so the run, is the same
    run([*_drive_argv(log, killed, 8), "--resume"])
    assert max_weight_difference(straight / "checkpoints/last.pt",
                                 killed / "checkpoints/last.pt") <= 1e-5
    assert [r.split(",")[0] for r in (killed / "metrics.csv").read_text().splitlines()[1:]] \
        == [r.split(",")[0] for r in (straight / "metrics.csv").read_text().splitlines()[1:]]
    assert (killed / "test.json").exists()
    scores = run(["drive", "eval", "--model", str(killed / "checkpoints/last.pt"), "--data",
                  str(log)])
    assert "MAE" in scores


@pytest.mark.slow
def test_killed_two_process_detect_run_resumes_under_torchrun(tmp_path: Path) -> None:
    data = _kitti(tmp_path / "kitti")
    straight, killed = tmp_path / "straight", tmp_path / "killed"

    def argv(run_dir: Path) -> list[str]:
        return ["detect", "train", "--data", str(data), "--steps", "6", "--batch-size", "4",
                "--out", str(run_dir), *TINY_DETECTOR, "loop.checkpoint_every=3"]

    run(argv(straight), processes=2)
    kill_at_halt(argv(killed), 2, killed, step=3)
    assert load_checkpoint(killed / "checkpoints/last.pt")["step"] == 3
    run([*argv(killed), "--resume"], processes=2)
    assert max_weight_difference(straight / "checkpoints/last.pt",
                                 killed / "checkpoints/last.pt") == 0.0
    val = run(["detect", "val", "--model", str(killed / "checkpoints/last.pt"), "--data",
               str(data), "--device", "cpu"])
    assert "AP" in val
