"""The official devkit's own output on the 20 shared frames (devkit_golden/*/devkit.json).

Every case folder, every class the devkit evaluated (and no other), every difficulty: the
41 interpolated precision values and both APs, printed by the devkit with 6 decimals.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from roadsight.metrics.kitti_object import evaluate_kitti_object

GOLDEN = Path(__file__).resolve().parents[2].parent / "shared/data/kitti_object/devkit_golden"
CASES = sorted(p.name for p in GOLDEN.iterdir() if p.is_dir()) if GOLDEN.is_dir() else []


def test_every_golden_case_is_collected(shared_data):
    assert len(CASES) >= 9, CASES


@pytest.mark.parametrize("case", CASES)
def test_matches_the_official_devkit(shared_data, case):
    folder = shared_data / "kitti_object" / "devkit_golden" / case
    gt_dir = folder / "gt" if (folder / "gt").is_dir() else shared_data / "kitti_object/training"
    expected = json.loads((folder / "devkit.json").read_text())
    result = evaluate_kitti_object(gt_dir, folder / "det")
    assert set(result.classes) == set(expected)
    for name, cells in expected.items():
        for difficulty, want in cells.items():
            got = result.classes[name][difficulty]
            np.testing.assert_allclose(got.precision, want["precision"], atol=1e-3, rtol=0,
                                       err_msg=f"{case} {name} {difficulty}")
            assert got.ap_r40 == pytest.approx(want["ap_r40"], abs=1e-3)
            assert got.ap_r11 == pytest.approx(want["ap_r11"], abs=1e-3)
