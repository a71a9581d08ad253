"""Our SORT against an independent, frame-by-frame transcription of the reference's rules.

The oracle below is written from the reference SORT's description (abewley/sort, ``Sort`` with
``max_age=1, min_hits=3, iou_threshold=0.3``): one object per track with a 7-state matrix
Kalman filter, ``time_since_update`` / ``hit_streak`` counters, solve-then-gate association.
It shares no code with ``roadsight.track``; the vectorised tracker must report the same
tracks, with the same boxes, frame by frame.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from roadsight.track.association import assign, assign_sort_reference
from roadsight.track.sort import SortTracker


def _to_z(box: np.ndarray) -> np.ndarray:
    w, h = box[2] - box[0], box[3] - box[1]
    return np.asarray([box[0] + w / 2, box[1] + h / 2, w * h, w / h])


def _to_box(x: np.ndarray) -> np.ndarray:
    w = np.sqrt(x[2] * x[3])
    h = x[2] / w
    return np.asarray([x[0] - w / 2, x[1] - h / 2, x[0] + w / 2, x[1] + h / 2])


class _OracleTrack:
    F = np.eye(7) + np.eye(7, k=4)
    H = np.eye(4, 7)
    R = np.diag([1.0, 1.0, 10.0, 10.0])
    Q = np.diag([1.0, 1.0, 1.0, 1.0, 1e-2, 1e-2, 1e-4])

    def __init__(self, box: np.ndarray, track_id: int) -> None:
        self.x = np.zeros(7)
        self.x[:4] = _to_z(box)
        self.P = np.diag([10.0, 10.0, 10.0, 10.0, 1e4, 1e4, 1e4])
        self.id = track_id
        self.time_since_update = 0
        self.hit_streak = 0

    def predict(self) -> np.ndarray:
        if self.x[6] + self.x[2] <= 0:
            self.x[6] = 0.0
        self.x = self.F @ self.x
        self.P = self.F @ self.P @ self.F.T + self.Q
        if self.time_since_update > 0:
            self.hit_streak = 0
        self.time_since_update += 1
        return _to_box(self.x)

    def update(self, box: np.ndarray) -> None:
        self.time_since_update = 0
        self.hit_streak += 1
        y = _to_z(box) - self.H @ self.x
        S = self.H @ self.P @ self.H.T + self.R
        K = self.P @ self.H.T @ np.linalg.inv(S)
        self.x = self.x + K @ y
        self.P = (np.eye(7) - K @ self.H) @ self.P


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros((len(a), len(b)))
    for i, p in enumerate(a):
        for j, q in enumerate(b):
            iw = max(0.0, min(p[2], q[2]) - max(p[0], q[0]))
            ih = max(0.0, min(p[3], q[3]) - max(p[1], q[1]))
            inter = iw * ih
            union = (p[2] - p[0]) * (p[3] - p[1]) + (q[2] - q[0]) * (q[3] - q[1]) - inter
            out[i, j] = inter / union
    return out


class _OracleSort:
    def __init__(self, max_age: int = 1, min_hits: int = 3, gate: float = 0.3) -> None:
        self.max_age, self.min_hits, self.gate = max_age, min_hits, gate
        self.tracks: list[_OracleTrack] = []
        self.frame_count = 0
        self.next_id = 0

    def update(self, dets: np.ndarray) -> dict[int, np.ndarray]:
        self.frame_count += 1
        predicted = np.asarray([t.predict() for t in self.tracks]).reshape(-1, 4)
        iou = _iou(dets, predicted)
        matches: list[tuple[int, int]] = []
        if iou.size:
            above = iou > self.gate
            if above.sum(0).max() <= 1 and above.sum(1).max() <= 1:
                pairs = list(zip(*np.nonzero(above), strict=True))
            else:
                pairs = list(zip(*linear_sum_assignment(-iou), strict=True))
            matches = [(d, t) for d, t in pairs if iou[d, t] >= self.gate]
        matched_dets = {d for d, _ in matches}
        for d, t in matches:
            self.tracks[t].update(dets[d])
        for d in range(len(dets)):
            if d not in matched_dets:
                self.tracks.append(_OracleTrack(dets[d], self.next_id))
                self.next_id += 1
        reported = {t.id: _to_box(t.x) for t in self.tracks
                    if t.time_since_update < 1
                    and (t.hit_streak >= self.min_hits or self.frame_count <= self.min_hits)}
        self.tracks = [t for t in self.tracks if t.time_since_update <= self.max_age]
        return reported


def _random_sequence(seed: int, n_frames: int = 60) -> list[np.ndarray]:
    """Cars moving at constant speed, with dropped detections, jitter and false positives."""
    rng = np.random.default_rng(seed)
    n_objects = 6
    start = rng.uniform([50, 80], [900, 250], size=(n_objects, 2))
    velocity = rng.uniform(-12, 12, size=(n_objects, 2))
    size = rng.uniform([40, 30], [140, 90], size=(n_objects, 2))
    frames = []
    for f in range(n_frames):
        boxes = []
        for k in range(n_objects):
            if rng.random() < 0.2:  # missed detection
                continue
            corner = start[k] + f * velocity[k] + rng.normal(0, 2, 2)
            boxes.append([*corner, *(corner + size[k] * rng.uniform(0.95, 1.05, 2))])
        for _ in range(rng.poisson(0.7)):  # false positives
            corner = rng.uniform([0, 0], [1100, 300])
            boxes.append([*corner, *(corner + rng.uniform(20, 80, 2))])
        frames.append(np.asarray(boxes, np.float64).reshape(-1, 4)[rng.permutation(len(boxes))])
    return frames


@pytest.mark.parametrize("seed", range(8))
def test_sort_reports_what_the_reference_rules_report(seed: int) -> None:
    ours, oracle = SortTracker(), _OracleSort()
    id_map: dict[int, int] = {}
    reports = 0
    for dets in _random_sequence(seed):
        expected = oracle.update(dets)
        got = ours.update(dets, np.full(len(dets), 0.9), np.full(len(dets), "Car", "<U14"))
        assert len(got) == len(expected)
        for track_id, box in zip(got.track_id.tolist(), got.boxes, strict=True):
            # pair our id with the oracle's by the reported box; the pairing must never change
            partner = min(expected, key=lambda k: np.abs(expected[k] - box).max())
            np.testing.assert_allclose(box, expected[partner], atol=1e-6)
            assert id_map.setdefault(partner, track_id) == track_id
            reports += 1
    assert len(set(id_map.values())) == len(id_map)
    assert reports > 100  # the sequences exercise the rules, they are not empty


def test_a_track_survives_one_missed_frame_and_dies_at_the_second() -> None:
    box = np.asarray([[100.0, 100.0, 180.0, 160.0]])
    none = np.zeros((0, 4))
    tracker = SortTracker()

    def step(dets: np.ndarray) -> list[int]:
        n = len(dets)
        return tracker.update(dets, np.full(n, 0.9), np.full(n, "Car", "<U14")).track_id.tolist()

    ids = [step(box) for _ in range(5)]
    assert ids[-1] == [0]
    assert step(none) == []       # one missed frame: not reported, still alive
    # matched again: its streak restarts, so it is reported at its third match, and with the
    # same identity (a dead track would come back as id 1)
    assert [step(box) for _ in range(3)] == [[], [], [0]]
    tracker.reset()
    for _ in range(5):
        step(box)
    step(none)
    step(none)                    # the second missed frame deletes it
    assert step(box) == []        # so the object is born again, unreported
    assert tracker.tracks.track_id.tolist() == [1]


def test_reference_association_lets_a_sub_gate_pair_win_the_solve() -> None:
    # track 0 overlaps detection 0 well (0.5) and detection 1 a little (0.35); track 1 overlaps
    # detection 0 just under the gate (0.29). Maximising total IoU picks (0,1) + (1,0) = 0.64,
    # then drops (1,0) as under the gate: detection 0 is left unmatched.
    similarity = np.asarray([[0.5, 0.35], [0.29, 0.0]])
    reference = assign_sort_reference(similarity, 0.3)
    assert reference.matches.tolist() == [[0, 1]]
    assert reference.unmatched_detections.tolist() == [0]
    # gating first (our own tracker's rule) keeps the good pair instead
    assert assign(similarity, 0.3).matches.tolist() == [[0, 0]]
