"""Difficulty levels (devkit rules) and the statistics of a KITTI object root."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from roadsight.core.errors import FormatError
from roadsight.formats.kitti_object import ObjectLabels
from roadsight.formats.kitti_object_stats import difficulty_levels, object_statistics


def _car(height: float, occluded: int = 0, truncated: float = 0.0) -> tuple:
    return ("Car", truncated, occluded, 0.0, 100.0, 100.0, 150.0, 100.0 + height,
            1.5, 1.6, 3.9, 1.0, 1.7, 20.0, 0.0)


@pytest.mark.parametrize(("car", "level"), [
    (_car(40.0), 1),  # devkit: height must be > 40 for Easy, so exactly 40 px is Moderate
    (_car(40.01), 0),
    (_car(25.0), 3),  # not above 25 px: ignored everywhere
    (_car(25.5), 1),
    (_car(60, occluded=1), 1),
    (_car(60, occluded=2), 2),
    (_car(60, occluded=3), 3),
    (_car(60, truncated=0.15), 0),
    (_car(60, truncated=0.16), 1),
    (_car(60, truncated=0.30), 1),
    (_car(60, truncated=0.50), 2),
    (_car(60, truncated=0.51), 3),
])
def test_difficulty_level_follows_the_devkit_thresholds(car: tuple, level: int) -> None:
    assert difficulty_levels(ObjectLabels.from_rows([car])).tolist() == [level]


def _independent_counts(label_dir: Path) -> dict:
    """Objects per type and Car levels, counted straight from the text with plain Python."""
    objects: dict[str, int] = {}
    car_levels = {"easy": 0, "moderate": 0, "hard": 0, "ignored": 0}
    for path in sorted(label_dir.glob("*.txt")):
        for line in path.read_text().splitlines():
            fields = line.split()
            if not fields:
                continue
            objects[fields[0]] = objects.get(fields[0], 0) + 1
            if fields[0] != "Car":
                continue
            truncated, occluded = float(fields[1]), int(fields[2])
            height = float(fields[7]) - float(fields[5])
            for name, min_h, max_occ, max_trunc in (("easy", 40, 0, 0.15),
                                                    ("moderate", 25, 1, 0.30),
                                                    ("hard", 25, 2, 0.50)):
                if height > min_h and occluded <= max_occ and truncated <= max_trunc:
                    car_levels[name] += 1
                    break
            else:
                car_levels["ignored"] += 1
    return {"objects": objects, "car_levels": car_levels}


def test_statistics_of_the_real_sample_match_a_plain_count(shared_data: Path) -> None:
    root = shared_data / "kitti_object"
    stats = object_statistics(root)
    expected = _independent_counts(root / "training" / "label_2")
    assert stats["frames"] == 20
    assert {k: v for k, v in stats["objects"].items() if v} == expected["objects"]
    assert stats["levels"]["Car"] == expected["car_levels"]
    levels = expected["car_levels"]
    assert stats["counted"]["Car"] == {"easy": levels["easy"],
                                       "moderate": levels["easy"] + levels["moderate"],
                                       "hard": levels["easy"] + levels["moderate"] + levels["hard"]}
    # The devkit's numbers for labels as detections imply these counted totals.
    assert stats["counted"]["Car"] == {"easy": 12, "moderate": 22, "hard": 25}
    assert stats["counted"]["Pedestrian"] == {"easy": 6, "moderate": 9, "hard": 11}
    assert stats["image_sizes"] == {"1242x375": 17, "1238x374": 2, "1224x370": 1}
    n_car = expected["objects"]["Car"]
    assert stats["shares"]["Car"]["moderate_not_easy"] == pytest.approx(levels["moderate"] / n_car)
    assert stats["per_frame"]["Car"] == pytest.approx(n_car / 20)
    assert "DontCare" not in stats["levels"]


def test_car_shares_of_occlusion_and_truncation(shared_data: Path) -> None:
    label_dir = shared_data / "kitti_object" / "training" / "label_2"
    cars = [line.split() for p in sorted(label_dir.glob("*.txt"))
            for line in p.read_text().splitlines() if line.startswith("Car ")]
    shares = object_statistics(shared_data / "kitti_object")["shares"]["Car"]
    assert shares["occluded"] == pytest.approx(np.mean([int(c[2]) >= 1 for c in cars]))
    assert shares["truncated"] == pytest.approx(np.mean([float(c[1]) > 0.15 for c in cars]))


def test_statistics_of_listed_frames_only(shared_data: Path) -> None:
    stats = object_statistics(shared_data / "kitti_object", ["000000", "000001"])
    assert stats["frames"] == 2
    assert stats["objects"]["Pedestrian"] == 1
    assert stats["objects"]["DontCare"] == 4


def test_verify_refuses_a_label_without_image(shared_data: Path, tmp_path: Path) -> None:
    source = shared_data / "kitti_object" / "training"
    for folder in ("image_2", "label_2", "calib"):
        (tmp_path / folder).mkdir()
        for path in sorted((source / folder).iterdir())[:2]:
            (tmp_path / folder / path.name).symlink_to(path)
    (tmp_path / "label_2" / "000009.txt").write_text("")
    assert object_statistics(tmp_path)["frames"] == 2
    with pytest.raises(FormatError, match=r"000009\.txt: no image 000009\.png"):
        object_statistics(tmp_path, verify=True)
