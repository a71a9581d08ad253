"""Training through the shared loop: loss goes down on the real recording, resume is exact,
and the CLI trains, evaluates and compares."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from roadsight.cli.main import main
from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.seeding import seed_everything
from roadsight.core.trainer import LoopConfig
from roadsight.datasets.steering import SequenceConfig, SteeringSequences, time_split
from roadsight.drive.config import DriveConfig, OptimConfig
from roadsight.drive.models import ModelConfig, build_model
from roadsight.drive.train import make_loss_at, resolve_config, train
from roadsight.formats.udacity import (
    read_driving_log,
    write_driving_log,
)


def small_config(data: Path, steps: int, **model) -> DriveConfig:
    return DriveConfig(data=str(data), test=0.2, seed=3,
                       sequences=SequenceConfig(sequences=2, frames=5),
                       model=ModelConfig(hidden=8, **model),
                       loop=LoopConfig(steps=steps, log_every=2, checkpoint_every=3))


def test_short_training_reduces_loss_on_the_real_lake_recording(shared_data: Path,
                                                                tmp_path: Path) -> None:
    lake = read_driving_log(shared_data / "udacity_sim/lake/driving_log.csv")
    write_driving_log(tmp_path / "subsample.csv", lake[:600].rows())  # absolute image paths
    config = resolve_config(DriveConfig(
        data=str(tmp_path / "subsample.csv"), test=0.0, seed=0,
        model=ModelConfig(arch="base"), optim=OptimConfig(lr=3e-3),
        loop=LoopConfig(steps=100, log_every=10, checkpoint_every=1000)))
    held = SteeringSequences(read_driving_log(tmp_path / "subsample.csv"), config.sequences,
                             seed=123)
    loss_at = make_loss_at(torch.device("cpu"))

    def held_loss(model) -> float:
        model.eval()
        with torch.no_grad():
            return float(np.mean([loss_at(model, held.batch_at(s))["loss"] for s in range(8)]))

    seed_everything(config.seed)
    before = held_loss(build_model(config.model))
    result = train(config, tmp_path / "run", progress=False)
    after = held_loss(result.model)
    assert after < 0.9 * before


def test_resume_continues_bit_for_bit(tiny_log: Path, tmp_path: Path) -> None:
    config = small_config(tiny_log, steps=6, arch="l2fb", feedback="pre")
    straight = train(config, tmp_path / "straight", progress=False)
    train(dataclasses.replace(config, loop=dataclasses.replace(config.loop, steps=3)),
          tmp_path / "split", progress=False)
    resumed = train(config, tmp_path / "split", resume=True, progress=False)
    a = load_checkpoint(straight.fit.last_path)["model"]
    b = load_checkpoint(resumed.fit.last_path)["model"]
    assert a.keys() == b.keys()
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)
    assert resumed.test.steering.mae == straight.test.steering.mae


def test_frozen_vgg16_without_weights_is_refused(tiny_log: Path) -> None:
    config = small_config(tiny_log, steps=1)
    config = dataclasses.replace(config, model=dataclasses.replace(
        config.model, backbone=dataclasses.replace(config.model.backbone, name="vgg16")))
    with pytest.raises(Exception, match="--weights PATH"):
        resolve_config(config)


def test_cli_train_then_eval_writes_json(tiny_log: Path, tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    with pytest.raises(SystemExit) as stop:
        main(["drive", "train", "--data", str(tiny_log), "--arch", "l2-fb-skip-gt",
              "--steps", "4", "--out", str(run), "--quiet", "--set", "sequences.frames=5",
              "--set", "model.hidden=8"])
    assert stop.value.code == 0
    assert "test (12 frames" in capsys.readouterr().out
    assert (run / "steering_histogram.png").is_file() and (run / "test_steering.png").is_file()
    saved = load_checkpoint(run / "checkpoints/last.pt", "drive")["config"]
    assert saved["model"]["arch"] == "l2fbskip" and saved["model"]["feedback"] == "gt"
    out = tmp_path / "scores.json"
    with pytest.raises(SystemExit) as stop:
        main(["drive", "eval", "--model", str(run / "checkpoints/last.pt"), "--data",
              str(tiny_log), "--json", str(out), "--plot", str(tmp_path / "plots")])
    assert stop.value.code == 0
    scores = json.loads(out.read_text())
    assert scores["frames"] == 60 and set(scores["steering"]) >= {"mae", "std", "rmse"}
    assert "L2 Fb Skip GT" in capsys.readouterr().out
    assert list((tmp_path / "plots").glob("*.png"))
    with pytest.raises(SystemExit) as stop:
        main(["drive", "predict", "--model", str(run / "checkpoints/last.pt"), "--data",
              str(tiny_log), "--out", str(tmp_path / "video.gif"), "--max-frames", "5"])
    assert stop.value.code == 0
    video = Image.open(tmp_path / "video.gif")
    assert video.n_frames == 5 and video.size == (80, 40 + 60)
    with pytest.raises(SystemExit) as stop:
        main(["drive", "predict", "--model", str(run / "checkpoints/last.pt"), "--data",
              str(tiny_log), "--out", str(tmp_path / "video.mp4"), "--max-frames", "4"])
    assert stop.value.code == 0
    import cv2

    capture = cv2.VideoCapture(str(tmp_path / "video.mp4"))
    decoded = []
    while (frame := capture.read())[0]:
        decoded.append(frame[1])
    capture.release()
    assert len(decoded) == 4 and decoded[0].shape == (40 + 60, 80, 3)


def test_cli_rejects_feedback_for_base(tiny_log: Path, tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["drive", "train", "--data", str(tiny_log), "--arch", "base", "--feedback", "gt",
              "--steps", "1", "--out", str(tmp_path / "r")])
    assert stop.value.code == 2
    assert "--feedback is only for l2fb and l2fbskip" in capsys.readouterr().err


def test_compare_writes_one_row_per_architecture(tiny_log: Path, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["drive", "compare", "--data", str(tiny_log), "--steps", "2", "--out",
              str(tmp_path), "--quiet", "--rows", "Base CNN,L2 Fb Skip PRE",
              "--set", "sequences.frames=5", "--set", "model.hidden=8"])
    assert stop.value.code == 0
    table = json.loads((tmp_path / "table.json").read_text())
    assert [r["architecture"] for r in table] == ["Base CNN", "L2 Fb Skip PRE"]
    assert table[0]["doc_mae"] == 0.036
    text = (tmp_path / "table.txt").read_text()
    assert "always 0" in text and "train med" in text and "MAE/zero" in text


def test_split_keeps_test_block_after_training_block(tiny_log: Path) -> None:
    train_log, _, test_log = time_split(read_driving_log(tiny_log), 0.0, 0.2)
    assert len(train_log) == 48 and len(test_log) == 12


def test_compare_folds_and_recordings_protocols(tiny_log: Path, tmp_path: Path,
                                                write_bar_log, capsys) -> None:
    common = ["--steps", "2", "--quiet", "--rows", "Base CNN,PilotNet", "--set",
              "sequences.frames=5", "--set", "model.hidden=8"]
    with pytest.raises(SystemExit) as stop:
        main(["drive", "compare", "--data", str(tiny_log), "--folds", "3", "--gap", "0.5",
              "--out", str(tmp_path / "f"), *common])
    assert stop.value.code == 0
    table = json.loads((tmp_path / "f/table.json").read_text())
    assert [r["architecture"] for r in table] == ["Base CNN", "PilotNet"]
    assert [len(r["splits"]) for r in table] == [3, 3]
    assert sum(s["frames"] for s in table[0]["splits"]) == 60  # every row tested once
    # Baselines on the same rows for every model: the same always-0 MAE per split.
    assert [s["zero_steering"]["mae"] for s in table[0]["splits"]] == \
        [s["zero_steering"]["mae"] for s in table[1]["splits"]]
    text = (tmp_path / "f/table.txt").read_text()
    assert "per split" in text and "fold 3/3" in text
    other = write_bar_log(tmp_path / "other", 30)
    with pytest.raises(SystemExit) as stop:
        main(["drive", "compare", "--data", str(tiny_log), "--data", str(tiny_log),
              "--test", str(other), "--out", str(tmp_path / "r"), *common])
    assert stop.value.code == 0
    table = json.loads((tmp_path / "r/table.json").read_text())
    assert [s["frames"] for s in table[0]["splits"]] == [30]
    with pytest.raises(SystemExit) as stop:
        main(["drive", "compare", "--data", str(tiny_log), "--protocol", "random-frames",
              "--test", "0.25", "--out", str(tmp_path / "x"), *common])
    assert stop.value.code == 0
    table = json.loads((tmp_path / "x/table.json").read_text())
    assert table[0]["splits"][0]["frames"] == 15
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main(["drive", "compare", "--data", str(tiny_log), "--folds", "3", "--protocol",
              "random-frames", "--out", str(tmp_path / "y"), *common])
    assert stop.value.code == 2
    assert "--folds is its own protocol" in capsys.readouterr().err


def test_compare_jobs_give_the_same_table(tiny_log: Path, tmp_path: Path) -> None:
    common = ["--data", str(tiny_log), "--folds", "2", "--steps", "2", "--quiet", "--rows",
              "Base CNN,L2 Fb GT", "--set", "sequences.frames=5", "--set", "model.hidden=8"]
    for jobs in ("1", "2"):
        with pytest.raises(SystemExit) as stop:
            main(["drive", "compare", *common, "--jobs", jobs, "--out", str(tmp_path / jobs)])
        assert stop.value.code == 0
    one, two = (json.loads((tmp_path / j / "table.json").read_text()) for j in ("1", "2"))
    assert [r["mae_mean"] for r in one] == [r["mae_mean"] for r in two]
