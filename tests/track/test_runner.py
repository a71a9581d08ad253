"""Detection files in, track files out; perturbed labels; ours beats SORT on the real labels."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from roadsight.cli.main import main_group
from roadsight.formats.kitti_tracking import (
    SeqmapEntry,
    read_tracking_labels,
    read_tracking_results,
    write_seqmap,
    write_tracking_results,
)
from roadsight.track.perturb import PerturbConfig, perturb_sequence
from roadsight.track.runner import build_tracker, track_sequence

REAL_FRAMES = {"0000": 154, "0001": 447, "0002": 233, "0003": 144, "0004": 314}


@pytest.fixture(scope="module")
def real_labels(shared_data: Path):
    folder = shared_data / "kitti_tracking/training/label_02"
    return {seq: read_tracking_labels(folder / f"{seq}.txt") for seq in REAL_FRAMES}


def test_perturbation_rates_and_determinism(real_labels) -> None:
    labels = real_labels["0001"]
    objects = int((labels.type != "DontCare").sum())
    first = perturb_sequence(labels, PerturbConfig(), np.random.default_rng(7))
    again = perturb_sequence(labels, PerturbConfig(), np.random.default_rng(7))
    np.testing.assert_array_equal(first.bbox, again.bbox)
    assert (first.track_id == -1).all() and first.score is not None
    assert ((first.score >= 0.05) & (first.score <= 1)).all()
    kept = round(len(first) / 1.1)   # detections = kept objects + 10% false positives
    assert 0.15 < 1 - kept / objects < 0.25
    clean = perturb_sequence(labels, PerturbConfig(drop_rate=0, jitter=0, false_positive_rate=0),
                             np.random.default_rng(0))
    assert len(clean) == objects


def test_tracking_clean_detections_reproduces_the_labels_boxes(real_labels) -> None:
    labels = real_labels["0003"]
    clean = perturb_sequence(labels, PerturbConfig(drop_rate=0, jitter=0, false_positive_rate=0),
                             np.random.default_rng(0))
    clean = replace(clean, score=np.full(len(clean), 0.9))  # a confident, perfect detector
    tracks = track_sequence(build_tracker("bytetrack"), clean, REAL_FRAMES["0003"])
    assert (tracks.track_id >= 0).all()
    assert len(tracks) > 0.95 * len(clean)
    # the filter smooths, but on noise-free input it stays within a few pixels
    objects = labels.select(labels.type != "DontCare")
    first = objects.at_frame(0)
    reported = tracks.at_frame(0)
    assert np.abs(np.sort(reported.bbox[:, 0]) - np.sort(first.bbox[:, 0])).max() < 1e-6


def test_track_run_and_eval_commands(real_labels, tmp_path: Path, shared_data: Path) -> None:
    seqs = {"0003": REAL_FRAMES["0003"]}
    rng = np.random.default_rng(0)
    write_tracking_results(tmp_path / "det/0003.txt",
                           perturb_sequence(real_labels["0003"], PerturbConfig(), rng))
    write_seqmap(tmp_path / "seqmap", [SeqmapEntry(s, 0, n) for s, n in seqs.items()])
    runner = CliRunner()
    run = runner.invoke(main_group, ["track", "run", "--det", str(tmp_path / "det"), "--out",
                                     str(tmp_path / "out"), "--tracker", "sort"])
    assert run.exit_code == 0, run.output
    tracks = read_tracking_results(tmp_path / "out/0003.txt", n_frames=seqs["0003"])
    assert len(tracks) > 0 and (tracks.track_id >= 0).all()
    compare = runner.invoke(main_group, [
        "track", "eval", "--det", str(tmp_path / "det"), "--gt", str(shared_data /
        "kitti_tracking"), "--seqmap", str(tmp_path / "seqmap"), "--json",
        str(tmp_path / "cmp.json")])
    assert compare.exit_code == 0, compare.output
    assert "== sort" in compare.output and "== bytetrack" in compare.output
    report = json.loads((tmp_path / "cmp.json").read_text())
    assert set(report) == {"sort", "bytetrack"}
    assert set(report["sort"]["classes"]) == {"car", "pedestrian"}


def test_perturb_command_writes_detection_files(tmp_path: Path, shared_data: Path) -> None:
    run = CliRunner().invoke(main_group, ["track", "perturb", "--gt",
                                          str(shared_data / "kitti_tracking"), "--out",
                                          str(tmp_path / "det"), "--seed", "3"])
    assert run.exit_code == 0, run.output
    for seq, n_frames in REAL_FRAMES.items():
        det = read_tracking_results(tmp_path / f"det/{seq}.txt", n_frames=n_frames)
        assert (det.track_id == -1).all()


def test_ours_beats_sort_by_one_hota_on_the_real_labels(real_labels, tmp_path: Path,
                                                        shared_data: Path) -> None:
    """Acceptance: 20% misses (half in bursts), 5% jitter, 10% false positives."""
    from roadsight.metrics.tracking import evaluate_kitti_tracking

    write_seqmap(tmp_path / "seqmap", [SeqmapEntry(s, 0, n) for s, n in REAL_FRAMES.items()])
    detections = {seq: perturb_sequence(labels, PerturbConfig(),
                                        np.random.default_rng([0, *seq.encode()]))
                  for seq, labels in real_labels.items()}
    scores = {}
    for name in ("sort", "bytetrack"):
        tracker = build_tracker(name)
        for seq, det in detections.items():
            write_tracking_results(tmp_path / name / f"{seq}.txt",
                                   track_sequence(tracker, det, REAL_FRAMES[seq]))
        scores[name] = evaluate_kitti_tracking(shared_data / "kitti_tracking", tmp_path / name,
                                               tmp_path / "seqmap").classes
    for cls in ("car", "pedestrian"):
        assert scores["bytetrack"][cls]["HOTA"] >= scores["sort"][cls]["HOTA"] + 1.0, cls
