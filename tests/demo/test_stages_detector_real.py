"""The demo's detector stage also scores real KITTI frames and draws one with its detections."""

from __future__ import annotations

import os

import numpy as np

from roadsight.demo.report import _detector_real
from roadsight.demo.stages_detector import real_frames_eval, real_kitti_roots
from roadsight.formats.kitti_object import ObjectLabels, write_image, write_labels
from roadsight.report.html import Report


def _root(path, ids, cars):
    for fid, n in zip(ids, cars, strict=True):
        write_image(path / "training" / "image_2" / f"{fid}.png",
                    np.full((60, 200, 3), 100, np.uint8))
        rows = [("Car", 0.0, 0, -10, 10 + 40 * k, 10, 40 + 40 * k, 50, -1, -1, -1, -1000,
                 -1000, -1000, -10) for k in range(n)]
        write_labels(path / "training" / "label_2" / f"{fid}.txt", ObjectLabels.from_rows(rows))
    return path


class FirstCar:
    """A predictor that finds exactly the first car of every frame (x 10..40)."""

    classes = ("Car", "Pedestrian", "Cyclist")
    input_size = (48, 96)

    def __call__(self, images):
        return [{"boxes": np.array([[10.0, 10.0, 40.0, 50.0]]), "scores": np.array([0.9]),
                 "labels": np.array([1])} for _ in images]


def test_real_frames_are_pooled_and_one_is_drawn(tmp_path, monkeypatch) -> None:
    a = _root(tmp_path / "a", ["000000", "000001"], [1, 3])
    b = _root(tmp_path / "b", ["000020"], [2])
    monkeypatch.setenv("ROADSIGHT_REAL_KITTI", os.pathsep.join([str(a), str(b)]))
    assert real_kitti_roots() == [a, b]
    real = real_frames_eval(tmp_path / "real", FirstCar())
    assert real["frames"] == 3
    assert real["n_gt"]["Car"][1] == 6  # every Car of both roots in one evaluation
    assert real["sample"].endswith("real_000001.png")  # the frame with the most cars
    assert (tmp_path / "real" / "kitti_eval.json").exists()
    report = Report("t")
    _detector_real(report, real)
    page = "".join(report.parts)
    counts = "/".join(map(str, real["n_gt"]["Car"]))
    assert "real KITTI frames" in page and f"Car {counts}" in page
    car = real["rows"][0]
    assert car[0] == "Car" and 0 < car[2] < 100  # 3 of the 6 cars found, in one evaluation


def test_no_real_frames_is_said_not_failed(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("ROADSIGHT_REAL_KITTI", str(tmp_path / "missing"))
    assert real_kitti_roots() == []
    assert real_frames_eval(tmp_path / "real", None) is None
    assert not (tmp_path / "real").exists()
    report = Report("t")
    _detector_real(report, None)
    assert "No real KITTI frames found" in "".join(report.parts)
