"""Result and detection files as public detectors and other trackers write them go through
``track run``, ``eval kitti-tracking`` and ``eval kitti-object``, and are scored exactly as
the same files with our own placeholders (the columns that differ are never evaluated)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from roadsight.cli.main import main
from roadsight.formats.kitti_object import ObjectLabels, write_labels
from roadsight.formats.kitti_tracking import (
    SeqmapEntry,
    TrackingLabels,
    write_seqmap,
    write_tracking_labels,
)

N_FRAMES = 6
TAIL = "-1 -1 -1 -1000 -1000 -1000 -10"


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err, captured.err
    return stop.value.code, captured.out, captured.err


def _car_box(frame: int) -> list[float]:
    return [100.0 + 10 * frame, 100.0, 200.0 + 10 * frame, 180.0]


@pytest.fixture
def tracking_gt(tmp_path: Path) -> tuple[Path, Path]:
    """One fully visible car over six frames (track 0), and its seqmap."""
    n = N_FRAMES
    labels = TrackingLabels(
        frame=np.arange(n, dtype=np.int64), track_id=np.zeros(n, np.int64),
        type=np.full(n, "Car", "<U14"), truncated=np.zeros(n, np.int64),
        occluded=np.zeros(n, np.int64), alpha=np.full(n, -1.5),
        bbox=np.array([_car_box(f) for f in range(n)]), dimensions=np.ones((n, 3)),
        location=np.ones((n, 3)), rotation_y=np.zeros(n))
    root = tmp_path / "gt"
    write_tracking_labels(root / "label_02" / "0000.txt", labels)
    write_seqmap(tmp_path / "seqmap", [SeqmapEntry("0000", 0, n)])
    return root, tmp_path / "seqmap"


def _rows(track_id: int, unused: str, score: str = "0.95") -> str:
    """Tracking result rows of the car with ``unused`` as truncated and occluded."""
    return "".join(f"{f} {track_id} Car {unused} -10 "
                   + " ".join(f"{v:g}" for v in _car_box(f)) + f" {TAIL} {score}\n"
                   for f in range(N_FRAMES))


def test_track_run_accepts_public_detections_with_minus_one_fields(
        tmp_path: Path, tracking_gt: tuple[Path, Path], capsys) -> None:
    gt, seqmap = tracking_gt
    det = tmp_path / "det"
    det.mkdir()
    # The row, as public detection files write it (CRLF, as from Windows tools).
    (det / "0000.txt").write_text(_rows(-1, "-1 -1").replace("\n", "\r\n"))
    code, _, err = _run(["track", "run", "--det", str(det), "--out", str(tmp_path / "trk"),
                         "--seqmap", str(seqmap)], capsys)
    assert code == 0, err
    tracks = (tmp_path / "trk" / "0000.txt").read_text().splitlines()
    assert len(tracks) >= N_FRAMES - 2 and all(line.split()[1] == "0" for line in tracks)
    code, _, err = _run(["eval", "kitti-tracking", "--gt", str(gt), "--res",
                         str(tmp_path / "trk"), "--seqmap", str(seqmap), "--classes", "car"],
                        capsys)
    assert code == 0, err


@pytest.mark.parametrize("unused", ["-1 -1", "0.00 0.00", "-1 0.5", "1 2"])
def test_eval_kitti_tracking_scores_other_trackers_files_like_ours(
        tmp_path: Path, tracking_gt: tuple[Path, Path], unused: str, capsys) -> None:
    gt, seqmap = tracking_gt
    scores = {}
    for name, fields, line_end in (("ours", "0 0", "\n"), ("theirs", unused, "  \r\n")):
        res = tmp_path / name
        res.mkdir()
        (res / "0000.txt").write_bytes(
            _rows(7, fields, score="1.5e0").replace("\n", line_end).encode())
        code, _, err = _run(["eval", "kitti-tracking", "--gt", str(gt), "--res", str(res),
                             "--seqmap", str(seqmap), "--classes", "car",
                             "--json", str(tmp_path / f"{name}.json")], capsys)
        assert code == 0, err
        scores[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert scores["theirs"] == scores["ours"]
    assert scores["ours"]["classes"]["car"]["HOTA"] == pytest.approx(100.0)


def test_eval_kitti_object_scores_results_whatever_their_unused_fields(tmp_path: Path,
                                                                       capsys) -> None:
    # 41 frames of one car each: enough recall points for AP|R40 to reach 100.
    gt = tmp_path / "label_2"
    box = "-10 387.63 141.54 463.81 203.12"   # 61.6 px high: counted in Easy
    car = ObjectLabels.from_rows([("Car", 0.0, 0, -10, 387.63, 141.54, 463.81, 203.12, 1.67,
                                   1.87, 3.69, -16.53, 2.39, 58.49, 1.57)])
    for frame in range(41):
        write_labels(gt / f"{frame:06d}.txt", car)
    aps = []
    for name, unused in (("ours", "-1 -1"), ("theirs", "0.00 0.5")):
        det = tmp_path / name
        det.mkdir()
        for frame in range(41):   # lower-case type, CRLF, scores above 1 in exponent form
            (det / f"{frame:06d}.txt").write_text(
                f"car {unused} {box} {TAIL} {1 + frame / 10:.2e}\r\n")
        code, _, err = _run(["eval", "kitti-object", "--gt", str(gt), "--det", str(det),
                             "--classes", "Car", "--json", str(tmp_path / f"{name}.json")],
                            capsys)
        assert code == 0, err
        aps.append(json.loads((tmp_path / f"{name}.json").read_text())["classes"]["Car"])
    assert aps[0] == aps[1]
    assert aps[0]["moderate"]["ap_r40"] == pytest.approx(100.0)
