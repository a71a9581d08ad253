"""Tracking frames seen as object-benchmark frames, for per-frame detection AP."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from roadsight.core.errors import FormatError
from roadsight.formats.kitti_tracking import (
    CONVERSION_NOTE,
    TrackingLabels,
    object_frames,
    object_results,
    read_tracking_labels,
    to_object_labels,
    write_tracking_labels,
    write_tracking_results,
)

ROW = "{frame} {tid} {kind} {trunc} 0 -1.5 10 20 110 80 1.5 1.6 3.9 1.0 1.7 20.0 -1.57"


def _labels(tmp_path: Path, rows: list[str]) -> Path:
    path = tmp_path / "training/label_02/0007.txt"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(r + "\n" for r in rows))
    return path


def test_truncation_levels_and_person_are_converted(tmp_path: Path) -> None:
    path = _labels(tmp_path, [ROW.format(frame=0, tid=0, kind="Car", trunc=0),
                              ROW.format(frame=0, tid=1, kind="Car", trunc=1),
                              ROW.format(frame=0, tid=2, kind="Person", trunc=2)])
    converted = to_object_labels(read_tracking_labels(path))
    np.testing.assert_array_equal(converted.truncated, [0.0, 0.5, 1.0])
    assert converted.type.tolist() == ["Car", "Car", "Person_sitting"]
    assert converted.score is None
    assert "0.0/0.5/1.0" in CONVERSION_NOTE and "Person_sitting" in CONVERSION_NOTE


def test_every_frame_appears_even_without_labels(tmp_path: Path) -> None:
    _labels(tmp_path, [ROW.format(frame=0, tid=0, kind="Car", trunc=0),
                       ROW.format(frame=3, tid=0, kind="Car", trunc=0)])
    frames = object_frames(tmp_path, ["0007"], n_frames={"0007": 5})
    assert [name for name, _ in frames] == [f"0007_{n:06d}" for n in range(5)]
    assert [len(labels) for _, labels in frames] == [1, 0, 0, 1, 0]
    # without a frame count the image folder decides; without images, the last label
    assert len(object_frames(tmp_path, ["0007"])) == 4
    with pytest.raises(FormatError, match="past the sequence length"):
        object_frames(tmp_path, ["0007"], n_frames={"0007": 3})


def test_results_align_with_the_frames(tmp_path: Path) -> None:
    _labels(tmp_path, [ROW.format(frame=1, tid=0, kind="Car", trunc=0)])
    frames = object_frames(tmp_path, ["0007"], n_frames={"0007": 3})
    gt = read_tracking_labels(tmp_path / "training/label_02/0007.txt")
    det = TrackingLabels(**{**gt.__dict__, "score": np.asarray([0.7]),
                            "track_id": np.asarray([-1])})
    write_tracking_results(tmp_path / "res/0007.txt", det)
    results = object_results(tmp_path / "res", [name for name, _ in frames])
    assert [len(r) for r in results] == [0, 1, 0]
    assert results[1].score.tolist() == [0.7]


def test_labels_as_detections_score_full_ap_on_the_real_sequences(shared_data: Path) -> None:
    from roadsight.metrics.kitti_object import evaluate_arrays

    frames = object_frames(shared_data / "kitti_tracking", ["0000", "0003"])
    assert len(frames) == 154 + 144
    gt = [labels for _, labels in frames]
    det = []
    rng = np.random.default_rng(0)
    for labels in gt:
        real = labels[labels.type != "DontCare"]
        # distinct scores: the devkit places its recall thresholds by score, ties collapse them
        det.append(dataclasses.replace(real, score=rng.uniform(0.5, 1.0, len(real))))
    result = evaluate_arrays(gt, det)
    assert result.classes["Car"]["moderate"].ap_r40 == pytest.approx(100.0)
    # few pedestrians here: the devkit fills one recall step (1/40) per true positive, so with
    # under 40 GT a perfect detector scores below 100; check the matching instead
    for difficulty in ("easy", "moderate", "hard"):
        cell = result.classes["Pedestrian"][difficulty]
        assert cell.tp == cell.n_gt > 0 and cell.fp == 0


def test_written_labels_convert_like_the_originals(tmp_path: Path, shared_data: Path) -> None:
    labels = read_tracking_labels(shared_data / "kitti_tracking/training/label_02/0003.txt")
    write_tracking_labels(tmp_path / "label_02/0003.txt", labels)
    ours = object_frames(tmp_path, ["0003"])
    theirs = object_frames(shared_data / "kitti_tracking", ["0003"])
    assert all(a == b for (_, a), (_, b) in zip(ours, theirs, strict=True))
