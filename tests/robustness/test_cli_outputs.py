"""Commands that fail part-way leave no output behind: no JSON, plot or split file written
before the bad input was found, no half-written file, no temp file. And through the real
entry point (``python -m roadsight``) the user sees exit code 2 and exactly one line.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from roadsight.formats.kitti_object import (
    Calib,
    ObjectLabels,
    write_calib,
    write_image,
    write_labels,
    write_results,
)
from roadsight.formats.kitti_tracking import read_tracking_results

Cli = Callable[..., tuple[int, str, str]]  # the ``cli`` fixture of conftest.py
CAR = ("Car", 0.0, 0, 1.85, 387.63, 181.54, 423.81, 203.12, 1.67, 1.87, 3.69, -16.53, 2.39,
       58.49, 1.57)
PEDESTRIAN = ("Pedestrian", 0.0, 1, -0.2, 712.4, 143.0, 810.73, 307.92, 1.89, 0.48, 1.2, 1.84,
              1.47, 8.41, 0.01)
TRACK_ROWS = [
    "0 0 Car 0 0 -1.79 296.74 161.75 455.22 292.37 2.0 1.82 4.43 -4.55 1.85 13.41 -2.11 0.9",
    "1 0 Car 0 0 -1.79 294.89 156.02 452.19 284.62 2.0 1.82 4.43 -4.65 1.76 13.58 -2.12 0.8",
    "1 1 Pedestrian 0 1 0.2 712.4 143.0 810.73 307.92 1.89 0.48 1.2 1.84 1.47 8.41 0.01 0.7",
]
CORRUPT_ROW = ("Car 0.00 0 1.85 387.63 181.54 oops 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57"
               " 0.9\n")


def _leftovers(folder: Path) -> list[Path]:
    """Temp files of atomic writes that were never renamed."""
    return sorted(p for p in folder.rglob("*") if p.name.endswith(".tmp"))


@pytest.fixture
def kitti_root(tmp_path: Path) -> Path:
    """A 4-frame KITTI object root (images, labels, calib) made with our own writers."""
    root = tmp_path / "kitti"
    projection = np.array([[721.5, 0, 609.6, 0], [0, 721.5, 172.9, 0], [0, 0, 1, 0]])
    calib = Calib(P0=projection, P1=projection, P2=projection, P3=projection,
                  R0_rect=np.eye(3), Tr_velo_to_cam=np.eye(3, 4))
    for frame in range(4):
        fid = f"{frame:06d}"
        write_image(root / "training" / "image_2" / f"{fid}.png",
                    np.full((375, 1242, 3), 40 * frame, np.uint8))
        write_labels(root / "training" / "label_2" / f"{fid}.txt",
                     ObjectLabels.from_rows([CAR, PEDESTRIAN][: 1 + frame % 2]))
        write_calib(root / "training" / "calib" / f"{fid}.txt", calib)
    return root


@pytest.fixture
def detections(tmp_path: Path, kitti_root: Path) -> Path:
    """Result files for the 4 frames; the third one is corrupt on line 2."""
    det = tmp_path / "det"
    for frame in range(4):
        write_results(det / f"{frame:06d}.txt",
                      ObjectLabels.from_rows([(*CAR, 0.9)], with_score=True))
    bad = det / "000002.txt"
    bad.write_text(bad.read_text() + CORRUPT_ROW)
    return det


def test_kitti_eval_with_a_corrupt_result_file_writes_no_json_and_no_plots(
        kitti_root: Path, detections: Path, tmp_path: Path,
        cli: Cli) -> None:
    out, plots = tmp_path / "out" / "ap.json", tmp_path / "plots"
    code, _, err = cli(["eval", "kitti-object", "--gt", str(kitti_root), "--det",
                      str(detections), "--json", str(out), "--plots", str(plots)])
    assert code == 2
    assert f"{detections / '000002.txt'}:2:" in err
    assert not out.exists() and not plots.exists() and not _leftovers(tmp_path)


def test_kitti_eval_with_a_result_for_an_unknown_frame_writes_no_json(
        kitti_root: Path, tmp_path: Path, cli: Cli) -> None:
    det = tmp_path / "det"
    for fid in ("000000", "000099"):
        write_results(det / f"{fid}.txt", ObjectLabels.from_rows([(*CAR, 0.5)], with_score=True))
    out = tmp_path / "ap.json"
    code, _, err = cli(["eval", "kitti-object", "--gt", str(kitti_root), "--det", str(det),
                      "--json", str(out)])
    assert code == 2 and "000099" in err
    assert not out.exists() and not _leftovers(tmp_path)


@pytest.mark.parametrize("fraction", ["2", "-0.5", "0", "1"])
def test_data_split_with_an_impossible_fraction_writes_no_split(
        kitti_root: Path, fraction: str, cli: Cli) -> None:
    code, _, err = cli(["data", "split", "--root", str(kitti_root), "--val-fraction", fraction])
    assert code == 2 and "--val-fraction" in err
    assert not (kitti_root / "training" / "ImageSets").exists()
    assert not (kitti_root / "ImageSets").exists()


def test_data_split_on_a_root_without_images_writes_no_split(
        tmp_path: Path, cli: Cli) -> None:
    root = tmp_path / "empty-root"
    (root / "training" / "label_2").mkdir(parents=True)
    code, _, _ = cli(["data", "split", "--root", str(root)])
    assert code == 2
    assert [p for p in root.rglob("*") if p.is_file()] == []


def test_data_check_with_a_corrupt_label_writes_no_json(
        kitti_root: Path, tmp_path: Path, cli: Cli) -> None:
    label = kitti_root / "training" / "label_2" / "000001.txt"
    label.write_text(label.read_text() + "Bus 0 0 0 1 2 3 4 1 1 1 0 0 0 0\n")
    out = tmp_path / "stats.json"
    code, _, err = cli(["data", "check", "--root", str(kitti_root), "--json", str(out)])
    assert code == 2 and f"{label}:3:" in err
    assert not out.exists() and not _leftovers(tmp_path)


@pytest.mark.parametrize(("option", "value"), [("--k", "0"), ("--k", "-3")])
def test_detect_anchors_with_an_impossible_count_saves_nothing(
        kitti_root: Path, option: str, value: str, tmp_path: Path,
        cli: Cli) -> None:
    out = tmp_path / "anchors.yaml"
    code, _, err = cli(["detect", "anchors", "--data", str(kitti_root), option, value,
                      "--save", str(out)])
    assert code == 2 and option in err
    assert not out.exists()


@pytest.fixture
def tracking_detections(tmp_path: Path) -> Path:
    """Detections of two sequences: 0000 is fine, 0001 breaks on its second line."""
    det = tmp_path / "tracking-det"
    det.mkdir()
    (det / "0000.txt").write_text("".join(row + "\n" for row in TRACK_ROWS))
    (det / "0001.txt").write_text(TRACK_ROWS[0] + "\n" + TRACK_ROWS[1].replace("Car", "Bus")
                                  + "\n")
    return det


def test_track_run_stopped_by_a_corrupt_file_leaves_only_complete_files(
        tracking_detections: Path, tmp_path: Path, cli: Cli) -> None:
    out = tmp_path / "tracks"
    code, _, err = cli(["track", "run", "--det", str(tracking_detections), "--out", str(out)])
    assert code == 2 and f"{tracking_detections / '0001.txt'}:2:" in err
    assert not (out / "0001.txt").exists()
    for written in out.glob("*.txt") if out.exists() else []:
        assert len(read_tracking_results(written)) > 0  # complete and valid, not a stub
    assert not _leftovers(tmp_path)


@pytest.mark.parametrize(("option", "value"), [
    ("--drop", "1.5"), ("--drop", "-0.1"), ("--jitter", "-1"), ("--false-positives", "-1"),
])
def test_track_perturb_with_an_impossible_share_writes_nothing(
        option: str, value: str, tmp_path: Path, cli: Cli) -> None:
    gt = tmp_path / "gt" / "label_02"
    gt.mkdir(parents=True)
    (gt / "0000.txt").write_text("".join(" ".join(row.split()[:17]) + "\n"
                                         for row in TRACK_ROWS))
    out = tmp_path / "perturbed"
    code, _, err = cli(["track", "perturb", "--gt", str(gt.parent), "--out", str(out), option,
                      value])
    assert code == 2 and option in err
    assert not out.exists()


def test_kitti_tracking_eval_with_corrupt_results_writes_no_json(
        tracking_detections: Path, tmp_path: Path, cli: Cli) -> None:
    gt = tmp_path / "gt" / "label_02"
    gt.mkdir(parents=True)
    for seq in ("0000", "0001"):
        (gt / f"{seq}.txt").write_text("".join(" ".join(row.split()[:17]) + "\n"
                                               for row in TRACK_ROWS))
    seqmap = tmp_path / "seqmap.txt"
    seqmap.write_text("0000 empty 000000 000002\n0001 empty 000000 000002\n")
    out = tmp_path / "hota.json"
    code, _, err = cli(["eval", "kitti-tracking", "--gt", str(gt.parent), "--res",
                      str(tracking_detections), "--seqmap", str(seqmap), "--json", str(out)])
    assert code == 2 and "0001.txt" in err
    assert not out.exists() and not _leftovers(tmp_path)


def test_the_real_entry_point_prints_one_line_and_exits_2(
        kitti_root: Path, detections: Path, tmp_path: Path) -> None:
    out = tmp_path / "ap.json"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    done = subprocess.run([sys.executable, "-m", "roadsight", "eval", "kitti-object", "--gt",
                           str(kitti_root), "--det", str(detections), "--json", str(out)],
                          capture_output=True, text=True, timeout=120, env=env, check=False)
    assert done.returncode == 2
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    assert f"{detections / '000002.txt'}:2:" in lines[0]
    assert not out.exists()


@pytest.mark.parametrize(("option", "value", "extra"), [
    pytest.param("--steps", "-3", []),
    pytest.param("--batch-size", "0", ["--steps", "1"]),
])
def test_detect_train_with_an_impossible_number_creates_no_run(
        training_root: Path, tiny_detector: list[str], option: str, value: str,
        extra: list[str], tmp_path: Path, cli: Cli) -> None:
    run = tmp_path / "run"
    code, _, err = cli(["detect", "train", "--data", str(training_root), "--out", str(run),
                      "--weights", "none", "--device", "cpu", *extra, option, value,
                      *tiny_detector])
    assert code == 2 and option.lstrip("-").replace("-", "_") in err.replace("-", "_")
    assert not run.exists()


@pytest.mark.parametrize(("option", "value"), [
    ("--test", "2"), ("--val", "-0.5"),
    ("--steps", "-3"),
])
def test_drive_train_with_an_impossible_number_creates_no_run(
        driving_log: Path, option: str, value: str, tmp_path: Path,
        cli: Cli) -> None:
    run = tmp_path / "run"
    code, _, err = cli(["drive", "train", "--data", str(driving_log), "--out", str(run),
                      "--quiet", "--threads", "1", "--set", "sequences.frames=5",
                      "--set", "model.hidden=8", option, value])
    assert code == 2 and option.lstrip("-") in err
    assert not run.exists()


@pytest.mark.parametrize(("command", "option", "value"), [
    (["drive", "eval", "--data", "{log}"], "--last", "0"),
    (["drive", "eval", "--data", "{log}"], "--last", "1.5"),
    (["drive", "predict", "--data", "{log}", "--out", "{tmp}/drive.gif"], "--last", "-0.2"),
    (["drive", "predict", "--data", "{log}", "--out", "{tmp}/drive.gif"], "--max-frames", "0"),
    (["drive", "serve"], "--port", "70000"),
    (["drive", "serve"], "--max-messages", "0"),
    (["detect", "val", "--data", "{tmp}/log"], "--limit", "-1"),
    (["detect", "predict", "{log}", "--out", "{tmp}/pred"], "--draw-score", "1.5"),
    (["detect", "export", "--out", "{tmp}/model.onnx"], "--calib-frames", "0"),
])
def test_a_command_with_an_impossible_number_stops_before_loading_the_model(
        driving_log: Path, command: list[str], option: str, value: str, tmp_path: Path,
        cli: Cli) -> None:
    """The number is refused by click with exit 2, naming the option, before the (here
    unreadable) checkpoint is opened and before any output exists."""
    model = tmp_path / "model.pt"
    model.write_bytes(b"not a checkpoint")
    argv = [part.format(tmp=tmp_path, log=driving_log) for part in command]
    code, _, err = cli([*argv, option, value, "--model", str(model)])
    assert code == 2 and option in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log", "model.pt"]
