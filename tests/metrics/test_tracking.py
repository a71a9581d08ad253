"""TrackEval wrapper: perfect tracks score 100, a known identity switch scores as defined."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from roadsight.cli.main import main, main_group
from roadsight.core.errors import FormatError, RoadsightError
from roadsight.formats.kitti_tracking import (
    SeqmapEntry,
    TrackingLabels,
    read_tracking_labels,
    write_seqmap,
    write_tracking_labels,
    write_tracking_results,
)
from roadsight.metrics.tracking import METRIC_KEYS, evaluate_kitti_tracking, parse_classes

REAL_FRAMES = {"0000": 154, "0001": 447, "0002": 233, "0003": 144, "0004": 314}


def _as_results(labels: TrackingLabels, ids: np.ndarray | None = None) -> TrackingLabels:
    keep = labels.select(labels.type != "DontCare")
    values = {**keep.__dict__, "score": np.ones(len(keep))}
    if ids is not None:
        values["track_id"] = ids
    return TrackingLabels(**values)


def _one_car(n_frames: int) -> TrackingLabels:
    """One fully visible 100 px car moving right, id 0, in every frame."""
    n = n_frames
    x1 = 100.0 + 10.0 * np.arange(n)
    return TrackingLabels(
        frame=np.arange(n, dtype=np.int64), track_id=np.zeros(n, np.int64),
        type=np.full(n, "Car", "<U14"), truncated=np.zeros(n, np.int64),
        occluded=np.zeros(n, np.int64), alpha=np.zeros(n),
        bbox=np.stack([x1, np.full(n, 150.0), x1 + 120.0, np.full(n, 250.0)], axis=1),
        dimensions=np.ones((n, 3)), location=np.ones((n, 3)), rotation_y=np.zeros(n),
    )


@pytest.fixture()
def switch_case(tmp_path: Path) -> tuple[Path, Path, Path]:
    """One car for 10 frames; the tracker calls it 1 in frames 0-4 and 2 in frames 5-9."""
    gt = _one_car(10)
    write_tracking_labels(tmp_path / "gt/label_02/0000.txt", gt)
    ids = np.where(gt.frame < 5, 1, 2).astype(np.int64)
    write_tracking_results(tmp_path / "res/0000.txt", _as_results(gt, ids))
    write_seqmap(tmp_path / "seqmap", [SeqmapEntry("0000", 0, 10)])
    return tmp_path / "gt", tmp_path / "res", tmp_path / "seqmap"


def test_labels_as_tracks_score_perfect_on_the_real_files(shared_data: Path,
                                                          tmp_path: Path) -> None:
    label_dir = shared_data / "kitti_tracking/training/label_02"
    for seq in REAL_FRAMES:
        labels = read_tracking_labels(label_dir / f"{seq}.txt")
        write_tracking_results(tmp_path / "res" / f"{seq}.txt", _as_results(labels))
    write_seqmap(tmp_path / "seqmap", [SeqmapEntry(s, 0, n) for s, n in REAL_FRAMES.items()])
    result = evaluate_kitti_tracking(shared_data / "kitti_tracking", tmp_path / "res",
                                     tmp_path / "seqmap")
    assert set(result.classes) == {"car", "pedestrian"}
    for values in result.classes.values():
        for key in ("HOTA", "DetA", "AssA", "LocA", "MOTA", "MOTP", "IDF1"):
            assert values[key] == pytest.approx(100.0), key
        assert values["IDSW"] == 0 and values["ML"] == 0
    # Frag counts GT trajectories that are interrupted and resumed; the labels themselves
    # have such gaps (an object leaves and comes back), so perfect tracks still fragment.
    assert result.classes["car"]["MT"] > 100


def test_an_identity_switch_halves_association(switch_case: tuple[Path, Path, Path]) -> None:
    result = evaluate_kitti_tracking(*switch_case, classes=("car",))
    car = result.classes["car"]
    assert list(car) == list(METRIC_KEYS)
    assert car["IDSW"] == 1 and car["Frag"] == 0 and car["MT"] == 1
    assert car["MOTA"] == pytest.approx(90.0)  # 1 - (FN + FP + IDSW) / GT = 1 - 1/10
    assert car["DetA"] == pytest.approx(100.0)
    assert car["AssA"] == pytest.approx(50.0)  # each TP's pair covers 5 of 10 frames
    assert car["HOTA"] == pytest.approx(100.0 * math.sqrt(0.5))
    assert car["IDF1"] == pytest.approx(50.0)  # IDTP 5, IDFN 5, IDFP 5


def test_cli_writes_the_documented_json(switch_case: tuple[Path, Path, Path],
                                        tmp_path: Path) -> None:
    gt, res, seqmap = switch_case
    out = tmp_path / "out.json"
    run = CliRunner().invoke(main_group, ["eval", "kitti-tracking", "--gt", str(gt), "--res",
                                          str(res), "--seqmap", str(seqmap), "--json", str(out)])
    assert run.exit_code == 0, run.output
    assert "car" in run.output and "seqmap" in run.output
    data = json.loads(out.read_text())
    assert data["protocol"] == "trackeval-kitti-2d"
    assert set(data["classes"]) == {"car", "pedestrian"}
    assert set(data["classes"]["car"]) == set(METRIC_KEYS)
    assert data["classes"]["car"]["IDSW"] == 1


def test_detections_without_identities_are_refused(switch_case: tuple[Path, Path, Path]) -> None:
    gt, res, seqmap = switch_case
    untracked = _as_results(_one_car(10), np.full(10, -1, np.int64))
    write_tracking_results(res / "0000.txt", untracked)
    with pytest.raises(RoadsightError, match="track id -1"):
        evaluate_kitti_tracking(gt, res, seqmap)


def test_bad_inputs_name_the_file(switch_case: tuple[Path, Path, Path]) -> None:
    gt, res, seqmap = switch_case
    write_seqmap(seqmap, [SeqmapEntry("0000", 0, 5)])
    with pytest.raises(FormatError, match=r"0000.txt:6: frame 5 is past the sequence length"):
        evaluate_kitti_tracking(gt, res, seqmap)
    write_seqmap(seqmap, [SeqmapEntry("0001", 0, 10)])
    with pytest.raises(RoadsightError, match="no label file for sequence 0001"):
        evaluate_kitti_tracking(gt, res, seqmap)
    with pytest.raises(RoadsightError, match="KITTI tracking evaluates"):
        parse_classes("car,cyclist")
    with pytest.raises(SystemExit) as stop:
        main(["eval", "kitti-tracking", "--gt", str(gt), "--res", str(res), "--seqmap",
              str(seqmap)])
    assert stop.value.code == 2


def test_the_command_does_not_import_torch(switch_case: tuple[Path, Path, Path]) -> None:
    gt, res, seqmap = switch_case
    code = ("import sys\nfrom roadsight.cli.main import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit as stop:\n    assert stop.code == 0\n"
            "assert 'torch' not in sys.modules, 'torch was imported'\n")
    args = ["eval", "kitti-tracking", "--gt", str(gt), "--res", str(res), "--seqmap", str(seqmap)]
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert "HOTA" in done.stdout


def test_per_frame_ap_on_tracking_folders(shared_data: Path, tmp_path: Path) -> None:
    from roadsight.metrics.tracking import per_frame_ap

    label_dir = shared_data / "kitti_tracking/training/label_02"
    rng = np.random.default_rng(0)
    for seq in ("0001", "0003"):
        detections = _as_results(read_tracking_labels(label_dir / f"{seq}.txt"))
        detections = TrackingLabels(**{**detections.__dict__,
                                       "track_id": np.full(len(detections), -1),
                                       "score": rng.uniform(0.5, 1.0, len(detections))})
        write_tracking_results(tmp_path / "det" / f"{seq}.txt", detections)
    write_seqmap(tmp_path / "seqmap", [SeqmapEntry("0001", 0, 447), SeqmapEntry("0003", 0, 144)])
    result = per_frame_ap(shared_data / "kitti_tracking", tmp_path / "det", tmp_path / "seqmap")
    assert result.classes["Car"]["moderate"].ap_r40 == pytest.approx(100.0)
    assert result.classes["Pedestrian"]["moderate"].ap_r40 == pytest.approx(100.0)
    with pytest.raises(RoadsightError, match="no detection file for sequence"):
        per_frame_ap(shared_data / "kitti_tracking", tmp_path / "det")
