"""The preview sheet draws class-coloured boxes and hatched DontCare regions."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from roadsight.core.errors import RoadsightError
from roadsight.formats.kitti_object import ObjectLabels, write_image, write_labels
from roadsight.report.contact_sheet import CLASS_COLOURS, contact_sheet, dataset_kind


def test_car_outline_in_its_colour_and_dontcare_hatched(tmp_path):
    root = tmp_path / "kitti" / "training"
    write_image(root / "image_2" / "000000.png", np.zeros((375, 1242, 3), np.uint8))
    labels = ObjectLabels.from_rows([
        ("Car", 0.0, 0, 0.0, 100, 100, 300, 200, 1.5, 1.6, 3.9, 0.0, 1.65, 10.0, 0.0),
        ("DontCare", -1, -1, -10, 700, 100, 900, 300, -1, -1, -1, -1000, -1000, -1000, -10),
    ])
    write_labels(root / "label_2" / "000000.txt", labels)
    assert dataset_kind(tmp_path / "kitti") == "object"
    sheet = np.asarray(Image.open(contact_sheet(tmp_path / "kitti", tmp_path / "s.png", 1)))
    scale = 620 / 1242  # tiles are 620 px wide
    left = int(100 * scale)
    edge = sheet[int(120 * scale):int(180 * scale), left - 1:left + 2]
    assert (edge == CLASS_COLOURS["Car"]).all(axis=2).any()
    inside = sheet[int(120 * scale):int(280 * scale), int(720 * scale):int(880 * scale)]
    white = (inside == 255).all(axis=2)
    assert 0.05 < white.mean() < 0.6  # hatched: lines, not a filled box
    assert not (sheet[int(130 * scale):int(170 * scale), int(130 * scale):int(270 * scale)]
                .any(axis=2)).all()  # the car box is an outline


def test_unknown_folder_is_a_user_error(tmp_path):
    with pytest.raises(RoadsightError):
        dataset_kind(tmp_path)


def _one_frame_root(tmp_path):
    root = tmp_path / "kitti" / "training"
    write_image(root / "image_2" / "000000.png", np.zeros((375, 1242, 3), np.uint8))
    write_labels(root / "label_2" / "000000.txt", ObjectLabels.from_rows([
        ("Car", 0.0, 0, 0.0, 100, 100, 300, 200, 1.5, 1.6, 3.9, 0.0, 1.65, 10.0, 0.0)]))
    return tmp_path / "kitti"


def test_results_are_drawn_over_the_labels_above_the_score(tmp_path):
    from roadsight.formats.kitti_object import write_results

    root = _one_frame_root(tmp_path)
    rows = [("Car", -1, -1, -10, 600, 100, 800, 200, -1, -1, -1, -1000, -1000, -1000, -10, 0.9),
            ("Car", -1, -1, -10, 900, 100, 1100, 200, -1, -1, -1, -1000, -1000, -1000, -10, 0.2)]
    write_results(tmp_path / "res" / "000000.txt", ObjectLabels.from_rows(rows, with_score=True))
    sheet = np.asarray(Image.open(contact_sheet(root, tmp_path / "s.png", 1,
                                                results=tmp_path / "res", min_score=0.5)))
    scale = 620 / 1242

    def column(x: int, colour) -> bool:
        x = int(x * scale)
        strip = sheet[int(120 * scale):int(180 * scale), x - 1:x + 2]
        return bool((strip == colour).all(axis=2).any())

    assert column(600, CLASS_COLOURS["Car"])  # the confident detection
    assert not column(900, CLASS_COLOURS["Car"])  # below --min-score
    assert column(100, (255, 255, 255)) and not column(100, CLASS_COLOURS["Car"])  # the label
    # The same sheet as JPEG, by the suffix.
    assert contact_sheet(root, tmp_path / "s.jpg", 1).read_bytes()[:3] == b"\xff\xd8\xff"


def test_a_frame_without_its_result_file_is_named(tmp_path):
    root = _one_frame_root(tmp_path)
    (tmp_path / "res").mkdir()
    with pytest.raises(RoadsightError, match=r"res/000000.txt: no result file for frame 000000"):
        contact_sheet(root, tmp_path / "s.png", 1, results=tmp_path / "res")
    assert not (tmp_path / "s.png").exists()
