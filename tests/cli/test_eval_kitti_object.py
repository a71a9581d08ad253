"""``roadsight eval kitti-object``: the devkit's numbers on the 20 real frames, the JSON shape,
the plots and the user errors."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from roadsight.cli.main import main, main_group
from roadsight.formats.kitti_object import read_labels, write_results


@pytest.fixture(scope="module")
def labels_as_detections(shared_data, tmp_path_factory):
    """Every label row of the 20 shared frames as a detection with score 1."""
    label_dir = shared_data / "kitti_object/training/label_2"
    det_dir = tmp_path_factory.mktemp("labels_as_det")
    for path in sorted(label_dir.glob("*.txt")):
        labels = read_labels(path)
        scored = dataclasses.replace(labels, score=np.ones(len(labels)))
        write_results(det_dir / path.name, scored)
    return label_dir, det_dir


def _run(args):
    return CliRunner().invoke(main_group, args, catch_exceptions=False)


def test_labels_as_detections_give_exactly_the_devkit_values(labels_as_detections, tmp_path):
    label_dir, det_dir = labels_as_detections
    out = tmp_path / "eval.json"
    run = _run(["eval", "kitti-object", "--gt", str(label_dir), "--det", str(det_dir),
                "--json", str(out)])
    assert run.exit_code == 0, run.output
    data = json.loads(out.read_text())
    expected = {"Car": (27.50, 52.50, 60.00), "Pedestrian": (12.50, 20.00, 25.00),
                "Cyclist": (0.0, 0.0, 0.0)}
    for name, aps in expected.items():
        got = tuple(round(data["classes"][name][d]["ap_r40"], 2)
                    for d in ("easy", "moderate", "hard"))
        assert got == aps
    assert "27.50" in run.output and "52.50" in run.output and "60.00" in run.output
    assert "AP|R40 is KITTI's official metric" in run.output


def test_json_has_exactly_the_documented_shape(labels_as_detections, tmp_path):
    label_dir, det_dir = labels_as_detections
    out = tmp_path / "eval.json"
    _run(["eval", "kitti-object", "--gt", str(label_dir), "--det", str(det_dir), "--json",
          str(out), "--classes", "Car,Pedestrian"])
    data = json.loads(out.read_text())
    assert list(data) == ["protocol", "classes", "map_r40", "map_r11"]
    assert data["protocol"] == "kitti-2d-2019"
    assert list(data["classes"]) == ["Car", "Pedestrian"]
    for cells in data["classes"].values():
        assert list(cells) == ["easy", "moderate", "hard"]
        for cell in cells.values():
            assert list(cell) == ["ap_r40", "ap_r11", "precision", "recall", "n_gt"]
            assert len(cell["precision"]) == 41 and len(cell["recall"]) == 41
            assert all(isinstance(x, float) for x in cell["precision"] + cell["recall"])
            assert isinstance(cell["n_gt"], int)
    assert data["classes"]["Car"]["moderate"]["n_gt"] == 22
    mean = np.mean([data["classes"][c][d]["ap_r40"] for c in ("Car", "Pedestrian")
                    for d in ("easy", "moderate", "hard")])
    assert data["map_r40"] == pytest.approx(mean)


def test_legacy_devkit_flag_switches_the_protocol(labels_as_detections, tmp_path):
    label_dir, det_dir = labels_as_detections
    out = tmp_path / "eval.json"
    run = _run(["eval", "kitti-object", "--gt", str(label_dir), "--det", str(det_dir),
                "--json", str(out), "--legacy-devkit"])
    assert "pre-2017" in run.output
    assert json.loads(out.read_text())["protocol"] == "kitti-2d-pre2017"


def test_plots_write_one_png_per_evaluated_class(labels_as_detections, tmp_path):
    label_dir, det_dir = labels_as_detections
    run = _run(["eval", "kitti-object", "--gt", str(label_dir), "--det", str(det_dir),
                "--plots", str(tmp_path / "plots"), "--classes", "Car,Cyclist"])
    assert run.exit_code == 0
    pngs = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert pngs == ["pr_car.png", "pr_cyclist.png"]
    assert (tmp_path / "plots/pr_car.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_split_file_selects_frames(labels_as_detections, tmp_path):
    label_dir, det_dir = labels_as_detections
    split = tmp_path / "val.txt"
    split.write_text("000000\n000001\n000002\n")
    run = _run(["eval", "kitti-object", "--gt", str(label_dir), "--det", str(det_dir),
                "--split", str(split)])
    assert run.exit_code == 0
    assert "3 frames" in run.output


def test_help_states_the_missing_frame_rules():
    run = _run(["eval", "kitti-object", "--help"])
    text = " ".join(run.output.split())
    assert "no result file is an image with no detections" in text
    assert "a result file for a frame that has no ground truth is an error" in text
    assert "SqueezeDet" in text


def test_stray_result_file_exits_2_with_one_line(labels_as_detections, tmp_path, capsys):
    label_dir, _ = labels_as_detections
    det_dir = tmp_path / "det"
    det_dir.mkdir()
    (det_dir / "777777.txt").write_text("")
    with pytest.raises(SystemExit) as stop:
        main(["eval", "kitti-object", "--gt", str(label_dir), "--det", str(det_dir)])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "777777.txt" in err


def test_eval_does_not_import_torch_or_matplotlib(labels_as_detections):
    label_dir, det_dir = labels_as_detections
    code = ("import sys\nfrom roadsight.cli.main import main\ntry:\n"
            f"    main(['eval', 'kitti-object', '--gt', {str(label_dir)!r}, '--det', "
            f"{str(det_dir)!r}])\nexcept SystemExit:\n    pass\n"
            "print('HEAVY', sorted(m for m in ('torch', 'matplotlib', 'scipy', 'PIL') "
            "if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert "HEAVY []" in done.stdout
