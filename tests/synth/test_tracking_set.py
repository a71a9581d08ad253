"""Tracking sequences: consistent identities, readable files, TrackEval scores labels as 100."""

from __future__ import annotations

import numpy as np
import pytest

from roadsight.formats.kitti_tracking import (
    KittiTrackingRoot,
    TrackingLabels,
    read_seqmap,
    read_tracking_labels,
    write_tracking_results,
)
from roadsight.synth.camera import Camera
from roadsight.synth.tracking_set import tracking_sequence, truncation_level, write_tracking_set

SMALL = Camera.kitti(621, 188)  # half resolution keeps the test quick


@pytest.fixture(scope="module")
def tracking_root(tmp_path_factory):
    out = tmp_path_factory.mktemp("tracking")
    split = write_tracking_set(out, sequences=2, frames=25, seed=5, camera=SMALL)
    return out, split


def test_layout_seqmaps_and_labels_read_back(tracking_root):
    out, split = tracking_root
    root = KittiTrackingRoot(out)
    assert root.sequences() == ["0000", "0001"]
    assert split == {"training_minus_val": ["0000"], "val": ["0001"]}
    for name, seqs in split.items():
        entries = read_seqmap(root.seqmap_path(name))
        assert [e.name for e in entries] == seqs and all(e.end == 25 for e in entries)
    for seq in root.sequences():
        assert root.frame_count(seq) == 25
        labels = read_tracking_labels(root.label_path(seq), n_frames=25)
        assert len(labels) > 0
        assert set(labels.type[labels.track_id < 0]) <= {"DontCare"}
        assert "Person_sitting" not in set(labels.type)


def test_track_ids_keep_their_class_and_move_smoothly(tracking_root):
    out, _ = tracking_root
    labels = read_tracking_labels(KittiTrackingRoot(out).label_path("0000"))
    tracked = labels.track_id >= 0
    multi_frame = 0
    for tid in np.unique(labels.track_id[tracked]):
        rows = labels.select(labels.track_id == tid)
        assert len(set(rows.type)) == 1
        if len(rows) >= 2:
            multi_frame += 1
            steps = np.diff(rows.location[:, [0, 2]], axis=0)
            gaps = np.diff(rows.frame)
            # At most ~20 m/s relative speed: a track never jumps across the street.
            assert (np.linalg.norm(steps, axis=1) <= 2.5 * gaps + 0.05).all()
    assert multi_frame >= 3


def test_objects_enter_and_leave_the_view():
    camera = Camera.kitti(414, 125)
    seen: dict[int, list[int]] = {}
    for t, _, rows in tracking_sequence(6, 0, 60, camera):
        for row in rows:
            if row[1] >= 0:
                seen.setdefault(row[1], []).append(t)
    assert any(frames[0] > 0 for frames in seen.values())  # someone enters later
    assert any(frames[-1] < 59 for frames in seen.values())  # someone leaves before the end


def test_truncation_levels_of_the_tracking_benchmark():
    assert [truncation_level(v) for v in (0.0, 0.01, 0.5, 0.51, 1.0)] == [0, 1, 1, 2, 2]


def test_trackeval_scores_labels_as_tracks_perfect(tracking_root, tmp_path):
    from roadsight.metrics.tracking import evaluate_kitti_tracking

    out, _ = tracking_root
    root = KittiTrackingRoot(out)
    for seq in root.sequences():
        gt = read_tracking_labels(root.label_path(seq))
        keep = gt.select(gt.track_id >= 0)
        tracks = TrackingLabels(keep.frame, keep.track_id, keep.type, keep.truncated,
                                keep.occluded, keep.alpha, keep.bbox, keep.dimensions,
                                keep.location, keep.rotation_y, np.ones(len(keep)))
        write_tracking_results(tmp_path / f"{seq}.txt", tracks)
    result = evaluate_kitti_tracking(out, tmp_path, root.seqmap_path("training_minus_val"),
                                     classes=("car",))
    assert result.classes["car"]["HOTA"] == pytest.approx(100.0)


def _follow(seed: int, sequence: int, frames: int, camera: Camera):
    """Step a world; yield (t, world, raster, drawn agents, labelled objects) per frame."""
    from roadsight.synth.labels import frame_labels
    from roadsight.synth.tracking_set import TrackingWorld

    world = TrackingWorld(seed, sequence, frames, camera)
    for t in range(frames):
        if t:
            world.advance()
        pose, s = world.ego_pose()
        frame, drawn = world.scene.render(camera, pose, s, np.random.default_rng([t]),
                                          image=False)
        objects, _ = frame_labels(frame.raster, drawn, world.scene, camera, pose)
        yield t, world, frame.raster, drawn, objects


def test_a_turning_car_rotates_in_view_and_its_box_holds_its_rendered_silhouette():
    from roadsight.synth.raster import BACKGROUND

    camera = Camera.kitti(414, 125)
    rotations: dict[int, list[float]] = {}
    for _, world, raster, drawn, objects in _follow(0, 4, 80, camera):
        for o in objects:
            if world.motions[o.track_id].turn is None and o.track_id not in rotations:
                continue  # a car that turned and parked keeps its entry (turn set to None)
            layer = drawn.index(o.agent)
            face = raster.face
            mine = (face != BACKGROUND) & (raster.face_obj[np.maximum(face, 0)] == layer)
            rows, cols = np.nonzero(mine)
            x1, y1, x2, y2 = o.box
            # every visible pixel of the turning car lies inside its (amodal) label box
            assert cols.min() >= x1 and cols.max() <= x2 and rows.min() >= y1 \
                and rows.max() <= y2
            rotations.setdefault(o.track_id, []).append(o.rotation_y)
    swing = {tid: float(np.abs(np.angle(np.exp(1j * (np.asarray(r) - r[0])))).max())
             for tid, r in rotations.items()}
    # a car swung round by over a third of its quarter turn while it was labelled
    assert max(swing.values()) > 0.6, swing


def test_some_pedestrians_stop_and_walk_back():
    from roadsight.synth.tracking_set import DT, TrackingWorld

    world = TrackingWorld(0, 4, 80, Camera.kitti(414, 125))
    stopper = next(i for i, m in enumerate(world.motions) if m.stop is not None
                   and m.stop.turns_back and m.stop.at + m.stop.duration < 7.0)
    stop = world.motions[stopper].stop
    agent = world.scene.agents[stopper]
    track = []
    for _ in range(79):
        world.advance()
        track.append((world.t * DT, agent.X, agent.Z, agent.psi))
    track = np.asarray(track)
    during = track[(track[:, 0] > stop.at + 0.05) & (track[:, 0] < stop.at + stop.duration)]
    assert np.ptp(during[:, 1]) == 0 and np.ptp(during[:, 2]) == 0  # stands still
    before = track[track[:, 0] < stop.at][-1]
    after = track[track[:, 0] > stop.at + stop.duration + 0.5][0]
    heading_change = np.angle(np.exp(1j * (after[3] - before[3])))
    assert abs(abs(heading_change) - np.pi) < 0.2  # faces the other way
    # and walks back: its next step goes the opposite way of its last one
    i_before = int(np.flatnonzero(track[:, 0] < stop.at)[-1])
    i_after = int(np.flatnonzero(track[:, 0] > stop.at + stop.duration + 0.5)[0])
    step_before = track[i_before, 1:3] - track[i_before - 1, 1:3]
    step_after = track[i_after + 1, 1:3] - track[i_after, 1:3]
    assert step_before @ step_after < 0


def test_val_split_size_can_be_chosen_and_is_checked_before_writing(tmp_path):
    from roadsight.core.errors import RoadsightError
    from roadsight.synth.tracking_set import split_sequences

    names = [f"{k:04d}" for k in range(6)]
    assert split_sequences(names) == {"training_minus_val": names[:5], "val": names[5:]}
    assert split_sequences(names, 4) == {"training_minus_val": names[:2], "val": names[2:]}
    with pytest.raises(RoadsightError, match="between 1 and 5"):
        write_tracking_set(tmp_path / "t", sequences=6, frames=2, seed=0, camera=SMALL,
                           val_sequences=6)
    assert not (tmp_path / "t").exists()
