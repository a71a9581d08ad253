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
