"""``roadsight eval kitti-object`` on a KITTI tracking folder: per-frame AP (Tables 4.1/4.2)."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from roadsight.cli.main import main
from roadsight.formats.kitti_tracking import read_tracking_labels, write_tracking_results


def _tracking_root(shared_data, tmp_path, sequences=("0000", "0001")):
    root = tmp_path / "gt"
    (root / "label_02").mkdir(parents=True)
    for seq in sequences:
        shutil.copy(shared_data / "kitti_tracking" / "training" / "label_02" / f"{seq}.txt",
                    root / "label_02" / f"{seq}.txt")
    return root


def _labels_as_results(root, out, sequences):
    out.mkdir()
    for seq in sequences:
        labels = read_tracking_labels(root / "label_02" / f"{seq}.txt")
        # Distinct scores, so the devkit's thresholds can separate every true positive.
        scores = np.linspace(1.0, 0.5, len(labels))
        write_tracking_results(out / f"{seq}.txt", dataclasses.replace(labels, score=scores))


def _run(argv, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    return stop.value.code, capsys.readouterr()


def test_tracking_folder_is_scored_per_frame_and_says_how_labels_convert(shared_data, tmp_path,
                                                                         capsys):
    sequences = ("0000", "0001")
    root = _tracking_root(shared_data, tmp_path, sequences)
    seqmap = tmp_path / "seqmap"
    n_frames = {s: int(read_tracking_labels(root / "label_02" / f"{s}.txt").frame.max()) + 1
                for s in sequences}
    seqmap.write_text("".join(f"{s} empty 000000 {n:06d}\n" for s, n in n_frames.items()))
    _labels_as_results(root, tmp_path / "det", sequences)
    code, out = _run(["eval", "kitti-object", "--gt", str(root), "--det", str(tmp_path / "det"),
                      "--seqmap", str(seqmap), "--json", str(tmp_path / "ap.json")], capsys)
    assert code == 0, out.err
    assert "Person -> Person_sitting" in out.out and "0/1/2 -> 0.0/0.5/1.0" in out.out
    result = json.loads((tmp_path / "ap.json").read_text())
    # Hundreds of counted cars: labels as detections reach 100 in every Car cell.
    for difficulty in ("easy", "moderate", "hard"):
        assert result["classes"]["Car"][difficulty]["ap_r40"] == pytest.approx(100.0)


def test_seqmap_with_object_data_is_refused(shared_data, tmp_path, capsys):
    code, out = _run(["eval", "kitti-object", "--gt",
                      str(shared_data / "kitti_object" / "training" / "label_2"), "--det",
                      str(tmp_path), "--seqmap", str(tmp_path / "x")], capsys)
    assert code == 2 and "--seqmap is for tracking data" in out.err
