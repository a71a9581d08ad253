"""Tracker rules: identities through a crossing, SORT's hit/age/gate rules, ByteTrack's stages."""

from __future__ import annotations

import numpy as np
import pytest

from roadsight.track.association import assign, iou_matrix
from roadsight.track.bytetrack import ByteTrackConfig, ByteTracker
from roadsight.track.kalman import SortMotion, XyahMotion
from roadsight.track.runner import build_tracker, track_frames
from roadsight.track.sort import SortConfig, SortTracker

CAR = np.asarray(["Car"], "<U14")


def _box(x: float, y: float = 100.0, w: float = 80.0, h: float = 60.0) -> np.ndarray:
    return np.asarray([x, y, x + w, y + h], np.float64)


def _frame(*boxes: np.ndarray, scores: list[float] | None = None, classes: list[str] | None = None):
    stacked = np.stack(boxes) if boxes else np.zeros((0, 4))
    n = len(stacked)
    return (stacked, np.asarray(scores if scores is not None else [0.9] * n),
            np.asarray(classes if classes is not None else ["Car"] * n, "<U14"))


def _crossing(n_frames: int = 30):
    """Car A drives right, car B left, same size and row: their boxes overlap mid-way."""
    return [_frame(_box(100 + 12 * t), _box(100 + 12 * (n_frames - 1) - 12 * t, y=104))
            for t in range(n_frames)]


def _identity_per_object(outputs) -> dict[int, set[int]]:
    """Which object (0 = A, 1 = B, by detection index) each reported track id covered."""
    covered: dict[int, set[int]] = {}
    for tracks in outputs:
        for track_id, det in zip(tracks.track_id, tracks.detection, strict=True):
            covered.setdefault(int(det), set()).add(int(track_id))
    return covered


@pytest.mark.parametrize("name", ["sort", "bytetrack"])
def test_perfect_detections_keep_identities_through_a_crossing(name: str) -> None:
    outputs = list(track_frames(build_tracker(name), _crossing()))
    covered = _identity_per_object(outputs)
    assert len(covered[0]) == 1 and len(covered[1]) == 1, covered
    assert covered[0] != covered[1]
    # after warm-up every frame reports both cars
    assert all(len(t) == 2 for t in outputs[3:])


def test_sort_reports_every_track_in_warm_up_later_ones_from_their_fourth_detection() -> None:
    tracker = SortTracker()
    reported = []
    for t in range(9):
        frame = _frame(_box(100 + 5 * t), _box(600 + 5 * t)) if t >= 4 else \
            _frame(_box(100 + 5 * t))
        reported.append(sorted(tracker.update(*frame).track_id.tolist()))
    # frames 0-2 are the reference's warm-up (frame_count <= min_hits): reported at once
    assert reported[:4] == [[0], [0], [0], [0]]
    # the car born at frame 4 has hit_streak 0, then 1, 2, 3: reported from frame 7
    assert reported[4:] == [[0], [0], [0], [0, 1], [0, 1]]


def test_sort_track_dies_at_its_second_missed_frame() -> None:
    tracker = SortTracker()
    ids = []
    for t in range(12):
        frame = _frame() if t in (4, 5) else _frame(_box(100 + 5 * t))
        ids.append(tracker.update(*frame).track_id.tolist())
    assert ids[3] == [0] and ids[4] == [] and ids[5] == []
    # the object comes back as a new track that must earn its three matches after its birth
    assert ids[6:10] == [[], [], [], [1]]


def test_sort_iou_gate_is_point_three() -> None:
    assert SortConfig().iou_gate == 0.3
    def second_id(x: float) -> list[int]:
        tracker = SortTracker(SortConfig(min_hits=1))
        tracker.update(*_frame(_box(100)))
        tracker.update(*_frame(_box(x)))
        # the track holding this frame's detection (a newborn one is not reported yet)
        return tracker.tracks.track_id[tracker.tracks.detection >= 0].tolist()

    # the first prediction stands still (no velocity yet), so IoU is with the first box
    assert iou_matrix(_box(100)[None], _box(138)[None])[0, 0] == pytest.approx(42 / 118)
    assert second_id(138) == [0]
    assert iou_matrix(_box(100)[None], _box(150)[None])[0, 0] == pytest.approx(30 / 130)
    assert second_id(150) == [1]


def test_tracks_never_switch_class() -> None:
    tracker = SortTracker(SortConfig(min_hits=1))
    tracker.update(*_frame(_box(100)))
    tracker.update(*_frame(_box(101), classes=["Pedestrian"]))
    held = tracker.tracks.detection >= 0
    # the pedestrian is a new track (id 1), not the car's track taking a new class
    assert tracker.tracks.track_id[held].tolist() == [1]
    assert tracker.tracks.cls[held].tolist() == ["Pedestrian"]
    assert tracker.tracks.cls[tracker.tracks.track_id == 0].tolist() == ["Car"]


def test_low_score_detection_keeps_a_track_alive_but_never_starts_one() -> None:
    tracker = ByteTracker()
    ids = []
    for t in range(10):
        score = 0.3 if 4 <= t <= 6 else 0.9     # occluded: the detector is unsure
        out = tracker.update(*_frame(_box(100 + 5 * t), scores=[score]))
        ids.append(out.track_id.tolist())
    assert all(i == [0] for i in ids)
    fresh = ByteTracker()
    assert all(len(fresh.update(*_frame(_box(300), scores=[0.3]))) == 0 for _ in range(5))
    assert len(fresh.tracks) == 0


def test_lost_track_is_recovered_with_its_identity_after_a_gap() -> None:
    tracker = ByteTracker()
    ids = []
    for t in range(20):
        hidden = 6 <= t <= 11   # six frames without any detection
        out = tracker.update(*(_frame() if hidden else _frame(_box(100 + 6 * t))))
        ids.append(out.track_id.tolist())
    assert ids[5] == [0] and ids[8] == [] and ids[12:] == [[0]] * 8


def test_lost_track_is_forgotten_after_its_buffer() -> None:
    tracker = ByteTracker(ByteTrackConfig(lost_buffer=3))
    for _ in range(3):
        tracker.update(*_frame(_box(100)))
    for _ in range(4):
        tracker.update(*_frame())
    assert len(tracker.tracks) == 0
    tracker.update(*_frame(_box(100)))
    assert tracker.tracks.track_id.tolist() == [1]


def test_observation_recovery_catches_a_track_whose_prediction_drifted() -> None:
    """A car that stops while hidden: its prediction runs ahead, its last box does not."""
    def run(recovery: bool) -> list[list[int]]:
        tracker = ByteTracker(ByteTrackConfig(recovery=recovery, virtual_reupdate=recovery))
        ids = []
        for t in range(16):
            x = 100 + 15 * min(t, 6)   # moves for 6 frames, then stands still
            hidden = 7 <= t <= 10
            ids.append(tracker.update(*(_frame() if hidden else _frame(_box(x)))).track_id
                       .tolist())
        return ids
    assert run(True)[11:] == [[0]] * 5
    assert run(False)[11:] != [[0]] * 5


def test_first_frame_tracks_are_reported_at_once_later_ones_after_two_hits() -> None:
    tracker = ByteTracker()
    assert len(tracker.update(*_frame(_box(100)))) == 1
    assert len(tracker.update(*_frame(_box(101), _box(400)))) == 1
    assert len(tracker.update(*_frame(_box(102), _box(401)))) == 2


@pytest.mark.parametrize("motion", [SortMotion(), XyahMotion()])
def test_kalman_learns_constant_velocity(motion) -> None:
    boxes = np.stack([_box(100 + 8 * t, y=50 + 2 * t) for t in range(15)])
    mean, cov = motion.initiate(boxes[:1])
    for box in boxes[1:]:
        mean, cov = motion.predict(mean, cov)
        mean, cov = motion.update(mean, cov, box[None])
    mean, cov = motion.predict(mean, cov)
    np.testing.assert_allclose(motion.to_boxes(mean)[0], _box(100 + 8 * 15, y=50 + 30), atol=1.5)
    np.testing.assert_allclose(motion.to_boxes(motion.initiate(boxes[:2])[0]), boxes[:2])


def test_assignment_gates_before_solving() -> None:
    similarity = np.asarray([[0.9, 0.35], [0.8, 0.1]])
    result = assign(similarity, 0.3)
    # the total is maximised: track 0 takes its second choice so that track 1 is matched too
    assert result.matches.tolist() == [[0, 1], [1, 0]]
    gated = assign(similarity, 0.5)
    assert gated.matches.tolist() == [[0, 0]]
    assert gated.unmatched_tracks.tolist() == [1] and gated.unmatched_detections.tolist() == [1]


def test_unknown_tracker_parameter_is_a_user_error() -> None:
    from roadsight.core.errors import RoadsightError
    with pytest.raises(RoadsightError, match="has no parameter"):
        build_tracker("sort", high_score=0.2)
    with pytest.raises(RoadsightError, match="unknown tracker"):
        build_tracker("deepsort")


def _with_second_box(shift: float, second_score: float, n_frames: int = 8) -> set[int]:
    """A tracked car (score 0.9) gains from frame 2 on a second box ``shift`` px beside it;
    the ids reported over the sequence."""
    tracker = ByteTracker()
    reported: set[int] = set()
    for t in range(n_frames):
        car = _box(100 + 4 * t)
        frame = _frame(car) if t < 2 else _frame(car, car + np.array([shift, 0, shift, 0]),
                                                  scores=[0.9, second_score])
        reported |= set(tracker.update(*frame).track_id.tolist())
    return reported


def test_a_lower_scored_second_box_on_a_tracked_car_starts_no_track() -> None:
    """What NMS leaves of a rescored candidate beside a car (IoU 0.33 here) is not a car."""
    assert _with_second_box(40, 0.7) == {0}
    # not beside it (IoU 0.23 < 0.3): another object, tracked
    assert _with_second_box(50, 0.7) == {0, 1}
    # scored above the tracked box: the detector is surer of it, so it is not a leftover
    assert _with_second_box(40, 0.95) == {0, 1}
    # the rule off (only identical boxes count): the old behaviour, a false track
    off = ByteTracker(ByteTrackConfig(birth_overlap=1.0))
    ids: set[int] = set()
    for t in range(8):
        car = _box(100 + 4 * t)
        frame = (_frame(car) if t < 2
                 else _frame(car, car + np.array([40, 0, 40, 0]), scores=[0.9, 0.7]))
        ids |= set(off.update(*frame).track_id.tolist())
    assert ids == {0, 1}


def test_reported_box_is_the_matched_detection_or_the_filter_posterior() -> None:
    def run(report_box: str) -> list[np.ndarray]:
        tracker = ByteTracker(ByteTrackConfig(report_box=report_box))
        # a car that accelerates: the filter lags the box it is given
        return [tracker.update(*_frame(_box(100 + t * t))).boxes for t in range(8)]
    for t, boxes in enumerate(run("detection")):
        np.testing.assert_array_equal(boxes, [_box(100 + t * t)])
    lagging = run("filter")
    assert not np.allclose(lagging[-1], [_box(100 + 49)], atol=0.5)


def test_unknown_report_box_is_a_config_error() -> None:
    from roadsight.core.errors import ConfigError

    with pytest.raises(ConfigError, match="report_box"):
        build_tracker("bytetrack", report_box="posterior")
