"""The fast evaluator equals a plain port of the devkit (devkit_oracle.py) on random input.

Random frames are drawn so that the tricky paths are common: boxes clustered around a few
centres (overlapping GT, several candidates per GT, detections shared between GTs),
heights around the 25 / 40 px limits, neighbour classes, DontCare, tied scores.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roadsight.formats.kitti_object import ObjectLabels, read_labels, read_results
from roadsight.metrics.kitti_object import evaluate_arrays


def _sibling(name: str):
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
        sys.modules[name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules[name])
    return sys.modules[name]


oracle = _sibling("devkit_oracle")

TYPES = ("Car", "Pedestrian", "Van", "Person_sitting", "Cyclist", "DontCare", "Truck")
# hypothesis leans towards the first element of a list: make that the common case.
HEIGHTS = (60.0, 40.0, 40.5, 39.5, 25.0, 25.5, 24.5, 30.0, 120.0, 10.0)
SCORES = (0.1, 0.5, 0.5, 0.9, 1.0)


@st.composite
def boxes(draw):
    centre = draw(st.sampled_from(((50.0, 50.0), (60.0, 55.0), (300.0, 80.0))))
    dx = draw(st.integers(-8, 8)) * 1.5
    dy = draw(st.integers(-8, 8)) * 1.5
    height = draw(st.sampled_from(HEIGHTS))
    width = draw(st.sampled_from((0.5, 1.0, 1.6))) * max(height, 20.0)
    x1, y1 = centre[0] + dx, centre[1] + dy
    return (x1, y1, x1 + width, y1 + height)


DETECTED = ("Car", "Pedestrian", "Cyclist")
JITTER = (0.0, 0.0, 1.5, -1.5, 4.0, -6.0, 12.0)


def _gt_row(draw) -> list:
    kind = draw(st.sampled_from(TYPES))
    truncated = draw(st.sampled_from((0.0, 0.15, 0.2, 0.4, 0.6)))
    return [kind, truncated, draw(st.integers(0, 3)), 0.0, *draw(boxes()), 1, 1, 1, 0, 0, 0, 0]


def _det_row(draw, kind: str, box) -> list:
    score = draw(st.sampled_from(SCORES) | st.floats(0.0, 1.0))
    return [kind, -1, -1, -10, *box, -1, -1, -1, -1000, -1000, -1000, -10, score]


@st.composite
def frame_pair(draw):
    """One frame: GT rows, and detections that are jittered copies of them (the right
    class, a confusable one or any), plus free boxes."""
    gt_rows = [_gt_row(draw) for _ in range(draw(st.sampled_from((4, 0, 1, 2, 3, 5, 6))))]
    det_rows = []
    for row in gt_rows:
        for _ in range(draw(st.sampled_from((1, 0, 2)))):
            same = row[0] if row[0] in DETECTED else "Car"
            kind = draw(st.sampled_from((same, same, *DETECTED)))
            x1, y1, x2, y2 = (c + draw(st.sampled_from(JITTER)) for c in row[4:8])
            box = (min(x1, x2), min(y1, y2), max(x1, x2), max(y1, y2))
            det_rows.append(_det_row(draw, kind, box))
    for _ in range(draw(st.integers(0, 3))):
        det_rows.append(_det_row(draw, draw(st.sampled_from(DETECTED)), draw(boxes())))
    order = draw(st.permutations(range(len(det_rows))))
    det_rows = [det_rows[i] for i in order]
    return (ObjectLabels.from_rows(gt_rows) if gt_rows else ObjectLabels.empty(),
            ObjectLabels.from_rows(det_rows, with_score=True) if det_rows
            else ObjectLabels.empty(with_score=True))


@st.composite
def data_sets(draw):
    frames = [draw(frame_pair()) for _ in range(draw(st.sampled_from((3, 1, 2, 4, 5))))]
    return [g for g, _ in frames], [d for _, d in frames]


def assert_same(fast, slow) -> None:
    assert set(fast.classes) == set(slow)
    for name, cells in slow.items():
        for difficulty, want in cells.items():
            got = fast.classes[name][difficulty]
            np.testing.assert_array_equal(got.precision, want["precision"])
            assert got.n_gt == want["n_gt"]
            assert list(got.thresholds) == want["thresholds"]
            if np.isfinite(want["ap_r40"]):
                assert abs(got.ap_r40 - want["ap_r40"]) <= 1e-9
                assert abs(got.ap_r11 - want["ap_r11"]) <= 1e-9
            if want["thresholds"]:
                tp, fp, fn = (np.array(want[k]) for k in ("tp", "fp", "fn"))
                best = int(np.argmax(2 * tp / np.maximum(2 * tp + fp + fn, 1)))
                assert (got.tp, got.fp, got.fn) == (tp[best], fp[best], fn[best])


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=data_sets(), legacy=st.booleans())
def test_fast_evaluator_equals_the_devkit_port(data, legacy):
    gt, det = data
    assert_same(evaluate_arrays(gt, det, legacy_devkit=legacy),
                oracle.evaluate(gt, det, legacy=legacy))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=data_sets(), order=st.randoms(use_true_random=False))
def test_permuting_frames_changes_nothing(data, order):
    gt, det = data
    perm = list(range(len(gt)))
    order.shuffle(perm)
    before = evaluate_arrays(gt, det)
    after = evaluate_arrays([gt[i] for i in perm], [det[i] for i in perm])
    assert set(before.classes) == set(after.classes)
    for name, cells in before.classes.items():
        for difficulty, cell in cells.items():
            other = after.classes[name][difficulty]
            np.testing.assert_array_equal(cell.precision, other.precision)
            assert (cell.tp, cell.fp, cell.fn) == (other.tp, other.fp, other.fn)


def test_oracle_reproduces_a_golden_case(shared_data):
    """The oracle itself is checked against the official devkit once (noisy_seed11)."""
    root = shared_data / "kitti_object"
    folder = root / "devkit_golden" / "noisy_seed11"
    ids = sorted(p.stem for p in (root / "training/label_2").glob("*.txt"))
    gt = [read_labels(root / "training/label_2" / f"{i}.txt") for i in ids]
    det = [read_results(folder / "det" / f"{i}.txt") if (folder / "det" / f"{i}.txt").exists()
           else ObjectLabels.empty(with_score=True) for i in ids]
    expected = json.loads((folder / "devkit.json").read_text())
    got = oracle.evaluate(gt, det)
    assert set(got) == set(expected)
    for name, cells in expected.items():
        for difficulty, want in cells.items():
            np.testing.assert_allclose(got[name][difficulty]["precision"], want["precision"],
                                       atol=1e-3, rtol=0)
    assert_same(evaluate_arrays(gt, det), got)


@pytest.mark.parametrize("seed", range(3))
def test_dense_crowds_match_the_devkit_port(seed):
    """Many overlapping pedestrians per frame: most GTs share candidates (the greedy rounds)."""
    rng = np.random.default_rng(seed)
    gt, det = [], []
    for _ in range(3):
        n, m = 12, 25
        base = rng.uniform(0, 60, (n, 2))
        boxes_gt = np.column_stack([base, base + np.array([30.0, 70.0])])
        rows = [["Pedestrian" if rng.random() < 0.8 else "Person_sitting", 0.0,
                 int(rng.integers(0, 3)), 0.0, *b, 1, 1, 1, 0, 0, 0, 0] for b in boxes_gt]
        gt.append(ObjectLabels.from_rows(rows))
        pick = boxes_gt[rng.integers(0, n, m)] + rng.normal(0, 3, (m, 4))
        pick[:, 2:] = np.maximum(pick[:, 2:], pick[:, :2] + 1)
        rows = [["Pedestrian", -1, -1, -10, *b, -1, -1, -1, -1000, -1000, -1000, -10,
                 float(rng.choice([0.3, 0.6, rng.random()]))] for b in pick]
        det.append(ObjectLabels.from_rows(rows, with_score=True))
    assert_same(evaluate_arrays(gt, det), oracle.evaluate(gt, det))


@pytest.mark.parametrize("legacy", [False, True])
def test_val_like_synthetic_set_matches_the_devkit_port(tmp_path, legacy):
    """100 frames of the benchmark's generator: realistic sizes, occlusion and confusions."""
    from roadsight.bench.eval_synthetic import write_eval_set

    label_dir, result_dir, _, _ = write_eval_set(tmp_path, n_frames=100, seed=5)
    ids = sorted(p.stem for p in label_dir.glob("*.txt"))
    gt = [read_labels(label_dir / f"{i}.txt") for i in ids]
    det = [read_results(result_dir / f"{i}.txt") for i in ids]
    assert_same(evaluate_arrays(gt, det, legacy_devkit=legacy),
                oracle.evaluate(gt, det, legacy=legacy))
