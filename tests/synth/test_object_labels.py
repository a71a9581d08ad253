"""Labels agree with pixels: boxes, occlusion, truncation, DontCare, statistics."""

from __future__ import annotations

import numpy as np
import pytest

from roadsight.formats.kitti_object import ObjectLabels
from roadsight.formats.kitti_object_stats import _summarize
from roadsight.synth.camera import KITTI_HEIGHT, KITTI_WIDTH, Camera
from roadsight.synth.labels import LabelRules, frame_labels, occlusion_level, truncation
from roadsight.synth.object_set import object_frame, object_scene
from roadsight.synth.scene import Scene

CAMERA = Camera.kitti()


def _labelled(seed: int, index: int):
    scene, pose, s = object_scene(seed, index)
    rng = np.random.default_rng(0)
    frame, drawn = scene.render(CAMERA, pose, s, rng, image=False)
    objects, dontcare = frame_labels(frame.raster, drawn, scene, CAMERA, pose)
    return scene, pose, s, objects, dontcare


def test_box_is_the_tight_bound_of_the_object_rendered_alone():
    checked = 0
    for index in range(4):
        scene, pose, s, objects, _ = _labelled(11, index)
        for obj in objects:
            alone = Scene(road=scene.road, look=scene.look)
            frame, _ = alone.render(CAMERA, pose, s, np.random.default_rng(0), agents=[obj.agent],
                                    image=False, props=False)
            ys, xs = np.nonzero(frame.raster.face >= 0)
            assert obj.box == (xs.min(), ys.min(), xs.max(), ys.max())
            checked += 1
    assert checked >= 10


def test_occlusion_level_follows_hidden_share_monotonically():
    assert [occlusion_level(h) for h in (0.0, 0.09, 0.1, 0.49, 0.5, 0.95)] == [0, 0, 1, 1, 2, 2]
    pairs = []
    for index in range(6):
        pairs += [(o.hidden, o.occluded) for o in _labelled(12, index)[3]]
    pairs.sort()
    levels = [level for _, level in pairs]
    assert levels == sorted(levels)
    assert {0, 1, 2} <= set(levels)


def test_truncated_objects_touch_the_image_border():
    seen = 0
    for index in range(10):
        for obj in _labelled(13, index)[3]:
            if obj.truncated > 0.01:
                x1, y1, x2, y2 = obj.box
                assert x1 <= 1 or y1 <= 1 or x2 >= CAMERA.width - 2 or y2 >= CAMERA.height - 2
                seen += 1
    assert seen >= 3


def test_truncation_is_the_share_of_the_box_outside_the_image():
    inside = (10.0, 10.0, 110.0, 60.0)
    assert truncation(inside, CAMERA) == 0.0
    half = (-50.5, 10.0, 49.5, 60.0)  # the image starts at -0.5 (pixel centres at integers)
    assert truncation(half, CAMERA) == pytest.approx(0.5)


def test_small_and_far_objects_become_dontcare_regions():
    rules = LabelRules()
    n_dontcare = 0
    for index in range(8):
        _, _, _, objects, dontcare = _labelled(14, index)
        n_dontcare += len(dontcare)
        for obj in objects:
            assert obj.box[3] - obj.box[1] >= rules.min_height
            assert np.linalg.norm(obj.location) <= rules.max_distance + 0.01
    assert n_dontcare >= 8


def test_label_thresholds_are_kitti_pixels_at_any_render_size():
    """A half-size frame labels the cars a KITTI-sized one does, down to 20 px of KITTI's."""
    half = Camera.kitti(KITTI_WIDTH // 2, KITTI_HEIGHT // 2)
    full_rules, rules = LabelRules(), LabelRules().for_camera(half)
    assert rules.min_height == pytest.approx(full_rules.min_height * half.height / KITTI_HEIGHT)
    assert rules.min_visible_pixels == 3
    small = 0
    for index in range(8):
        scene, pose, s = object_scene(14, index)
        frame, drawn = scene.render(half, pose, s, np.random.default_rng(0), image=False)
        for obj in frame_labels(frame.raster, drawn, scene, half, pose)[0]:
            height = obj.box[3] - obj.box[1]
            assert height >= rules.min_height
            small += height < full_rules.min_height  # DontCare if the rule ignored the size
    assert small >= 3


def test_labels_follow_kitti_geometry_conventions():
    for index in range(5):
        for obj in _labelled(15, index)[3]:
            x, y, z = obj.location
            assert y == pytest.approx(CAMERA.mount_height, abs=0.01)  # bottom centre on the road
            expected = (obj.rotation_y - np.arctan2(x, z) + np.pi) % (2 * np.pi) - np.pi
            assert abs((obj.alpha - expected + np.pi) % (2 * np.pi) - np.pi) < 0.02
            # The projected 3D box centre falls inside the 2D box (when not truncated).
            if obj.truncated == 0:
                u = CAMERA.fx * x / z + CAMERA.cx
                assert obj.box[0] - 2 <= u <= obj.box[2] + 2


def _statistics(seed: int, n: int) -> dict:
    from collections import Counter

    labels = [object_frame(seed, i, CAMERA, image=False).labels for i in range(n)]
    return _summarize(ObjectLabels.concat(labels), n, Counter())


def _assert_kitti_like(stats: dict, slack: float) -> None:
    per_frame, cars = stats["per_frame"], stats["shares"]["Car"]
    assert 3.0 - slack <= per_frame["Car"] <= 5.0 + slack
    assert per_frame["Pedestrian"] >= 0.5 - slack / 4
    assert per_frame["Cyclist"] >= 0.2 - slack / 8
    assert per_frame["DontCare"] >= 1.0 - slack / 4
    assert per_frame["Van"] > 0 and per_frame["Truck"] > 0 and per_frame["Misc"] > 0
    assert cars["moderate_not_easy"] >= 0.30 - slack / 10
    assert cars["occluded"] >= 0.20 - slack / 10
    assert cars["truncated"] >= 0.10 - slack / 10


def test_statistics_on_a_small_set_are_kitti_like():
    _assert_kitti_like(_statistics(21, 60), slack=0.5)


@pytest.mark.slow
def test_statistics_on_300_frames_meet_the_kitti_bars():
    _assert_kitti_like(_statistics(22, 300), slack=0.0)


def _labels_as_detections(labels: ObjectLabels) -> ObjectLabels:
    keep = labels.type != "DontCare"
    det = labels[keep]
    return ObjectLabels(det.type, det.truncated, det.occluded, det.alpha, det.bbox,
                        det.dimensions, det.location, det.rotation_y, np.ones(len(det)))


def _ap_check(seed: int, n: int, min_count: int) -> int:
    from roadsight.metrics.kitti_object import evaluate_arrays

    gt = [object_frame(seed, i, CAMERA, image=False).labels for i in range(n)]
    result = evaluate_arrays(gt, [_labels_as_detections(g) for g in gt])
    cells = 0
    for cls, by_difficulty in result.classes.items():
        for difficulty, cell in by_difficulty.items():
            if cell.n_gt >= min_count:
                assert cell.ap_r40 == pytest.approx(100.0), (cls, difficulty)
                assert cell.ap_r11 == pytest.approx(100.0), (cls, difficulty)
                cells += 1
    return cells


def test_labels_as_detections_score_perfect_where_enough_objects():
    # Fewer than 41 counted objects cap AP|R40 at 100 (n - 1) / 40: check the Car cells.
    assert _ap_check(31, 40, min_count=41) >= 1


@pytest.mark.slow
def test_labels_as_detections_score_100_in_every_cell_of_300_frames():
    assert _ap_check(32, 300, min_count=41) >= 6
