"""Ordinary mistakes on the command line of the data, eval and track groups, and texts in
``--help`` that must agree with the code and the README. Each case was found by trying it:
the command used to succeed silently, do the wrong thing or state a wrong number.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from roadsight.formats.kitti_object import ObjectLabels, write_image, write_labels
from roadsight.formats.kitti_tracking import SeqmapEntry, write_seqmap

Cli = Callable[..., tuple[int, str, str]]  # the ``cli`` fixture of conftest.py
README = Path(__file__).resolve().parents[2] / "README.md"


@pytest.fixture
def object_root(tmp_path: Path) -> Path:
    """Two frames of a KITTI object root, and an empty split file beside it."""
    root = tmp_path / "kitti"
    for fid in ("000000", "000001"):
        write_image(root / "training" / "image_2" / f"{fid}.png", np.zeros((8, 8, 3), np.uint8))
        write_labels(root / "training" / "label_2" / f"{fid}.txt", ObjectLabels.empty())
    (tmp_path / "empty.txt").write_text("\n")
    return root


def test_data_check_with_an_empty_split_is_refused_not_reported_as_a_data_set(
        object_root: Path, tmp_path: Path, cli: Cli) -> None:
    code, out, err = cli(["data", "check", "--root", str(object_root),
                          "--split", str(tmp_path / "empty.txt")])
    assert code == 2 and "no frames to check: the list of frames is empty" in err, err
    assert "frames: 0" not in out


def test_kitti_object_eval_with_an_empty_split_says_so(object_root: Path, tmp_path: Path,
                                                        cli: Cli) -> None:
    (tmp_path / "det").mkdir()
    code, _, err = cli(["eval", "kitti-object", "--gt", str(object_root), "--det",
                        str(tmp_path / "det"), "--split", str(tmp_path / "empty.txt")])
    # It used to blame the label folder ("no ground-truth label files"), which has two.
    assert code == 2 and "no frames to evaluate: the list of frames is empty" in err, err


def test_data_preview_refuses_a_name_that_is_not_a_png(object_root: Path, tmp_path: Path,
                                                       cli: Cli) -> None:
    code, _, err = cli(["data", "preview", str(object_root), "--out",
                        str(tmp_path / "sheet.txt")])
    assert code == 2 and "the file written is .png" in err, err
    assert not (tmp_path / "sheet.txt").exists()


def test_track_eval_with_no_tracker_named_is_refused(tmp_path: Path, cli: Cli) -> None:
    write_seqmap(tmp_path / "seqmap", [SeqmapEntry("0000", 0, 3)])
    code, out, err = cli(["track", "eval", "--det", str(tmp_path), "--gt", str(tmp_path),
                          "--seqmap", str(tmp_path / "seqmap"), "--trackers", " , "])
    assert code == 2 and "--trackers: no tracker named" in err, (code, out, err)


def test_track_eval_checks_every_tracker_name_before_tracking(tmp_path: Path,
                                                              cli: Cli) -> None:
    write_seqmap(tmp_path / "seqmap", [SeqmapEntry("0000", 0, 3)])
    code, out, err = cli(["track", "eval", "--det", str(tmp_path / "nowhere"), "--gt",
                          str(tmp_path), "--seqmap", str(tmp_path / "seqmap"),
                          "--trackers", "sort,sorty"])
    # The bad name is reported, not the missing detections sort would have stopped on.
    assert code == 2 and "unknown tracker 'sorty'" in err, (code, out, err)


def test_track_run_names_a_missing_detection_folder(tmp_path: Path, cli: Cli) -> None:
    code, _, err = cli(["track", "run", "--det", str(tmp_path / "nope"),
                        "--out", str(tmp_path / "out")])
    assert code == 2 and f"{tmp_path / 'nope'}: no such folder" in err, err


def test_demo_help_states_the_time_the_readme_measured(cli: Cli) -> None:
    if not README.is_file():
        pytest.skip("no README.md beside the tests (an installed package)")
    measured = re.search(r"about (\d+) minutes on 2 idle CPU cores", README.read_text())
    assert measured, "the README no longer states the demo's time"
    code, out, _ = cli(["demo", "--help"])
    assert code == 0
    assert f"about {measured.group(1)} minutes" in " ".join(out.split())


def test_video_train_steps_help_states_the_presets_steps(cli: Cli) -> None:
    from roadsight.video.config import PRESET_DIR, load_video_config

    steps = {load_video_config(p.stem).loop.steps for p in PRESET_DIR.glob("*.yaml")}
    code, out, _ = cli(["video", "train", "--help"])
    assert code == 0
    stated = re.search(r"--steps INTEGER RANGE\s+(.*?)\[x>=1\]", out, re.S)
    assert stated, out
    numbers = {int(n) for n in re.findall(r"\b\d{2,}\b", stated.group(1))}
    assert numbers == steps, f"--steps help says {numbers}, the presets train {steps} steps"


@pytest.mark.parametrize(("option", "kind", "why"), [("--plots", "file", "is a file"),
                                                      ("--json", "folder", "is a directory")])
def test_kitti_object_eval_with_an_output_of_the_wrong_kind_exits_2_before_evaluating(
        object_root: Path, tmp_path: Path, cli: Cli, option: str, kind: str, why: str) -> None:
    (tmp_path / "det").mkdir()
    target = tmp_path / "taken"
    target.mkdir() if kind == "folder" else target.write_text("keep")
    code, out, err = cli(["eval", "kitti-object", "--gt", str(object_root), "--det",
                          str(tmp_path / "det"), option, str(target)])
    # It was FileExistsError / IsADirectoryError after the evaluation had run.
    assert code == 2 and option in err and why in err, err
    assert out == ""
    assert target.is_dir() if kind == "folder" else target.read_text() == "keep"


def test_bench_detect_with_no_preset_named_is_refused_before_timing_the_peers(cli: Cli) -> None:
    code, _, err = cli(["bench", "detect", "--presets", " , "], deadline_s=10)
    assert code == 2 and "--presets: no preset named" in err, err


def test_track_run_and_perturb_refuse_to_write_over_their_input(tmp_path: Path,
                                                                cli: Cli) -> None:
    labels = tmp_path / "label_02"
    labels.mkdir()
    row = "0 0 Car 0 0 -1.5 10 20 110 80 1.5 1.6 3.9 1.0 1.7 20.0 -1.57"
    (labels / "0000.txt").write_text(row + "\n")
    code, _, err = cli(["track", "perturb", "--gt", str(tmp_path), "--out", str(labels)])
    assert code == 2 and "would overwrite the ground truth" in err, err
    assert (labels / "0000.txt").read_text() == row + "\n"
    det = tmp_path / "det"
    det.mkdir()
    (det / "0000.txt").write_text(row.replace(" 0 Car", " -1 Car") + " 0.9\n")
    before = (det / "0000.txt").read_text()
    code, _, err = cli(["track", "run", "--det", str(det), "--out", str(tmp_path / "." / "det")])
    assert code == 2 and "would overwrite the detections" in err, err
    assert (det / "0000.txt").read_text() == before
