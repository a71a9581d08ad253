"""KITTI tracking sequences: the ego car drives along a street full of moving road users.

Every road user keeps its identity (track id) for the whole sequence. Parked cars stand still;
cars drive in their lanes (some overtake the ego car and enter the view from the side, some
change lanes on multi-lane roads, the oncoming ones come towards it, and some in the outer
lanes slow down and turn off the road, rotating in view); pedestrians walk along the sidewalks
or cross the street, and some stop for a while and then walk on or turn back; cyclists ride at
the road edge. Objects enter and leave the view, pass behind each other and change their
aspect — what trackers and temporal detectors have to cope with. Frames are 0.1 s apart
(KITTI's 10 Hz).

Sequence ``k`` of seed ``s`` is drawn from ``default_rng([s, k])``, independent of the others;
the turns and stops come from a second generator, ``default_rng([s, k, 1])``, so adding them
left every other road user's path as it was.
"""

from __future__ import annotations

import multiprocessing
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from roadsight.core.errors import RoadsightError
from roadsight.formats.kitti_tracking import (
    KittiTrackingRoot,
    SeqmapEntry,
    TrackingLabels,
    write_seqmap,
    write_tracking_labels,
)
from roadsight.synth.camera import Camera
from roadsight.synth.labels import LabelledObject, frame_labels
from roadsight.synth.layout import add_scenery, add_traffic, sample_road, sample_section
from roadsight.synth.look import sample_look
from roadsight.synth.png import write_png
from roadsight.synth.road import CameraPose, CrossSection
from roadsight.synth.scene import Agent, Scene

DT = 0.1  # seconds between frames (KITTI records at 10 Hz)
STRIDE = 1.4  # metres walked per gait cycle


@dataclass
class Motion:
    """How an agent moves in road coordinates: along (ds/dt) and across (du/dt) the road."""

    s: float
    u: float
    speed_s: float
    speed_u: float
    heading_offset: float  # added to the road heading (pi: oncoming, +-pi/2: crossing)
    target_u: float | None = None  # lane change in progress: the lateral offset it steers to
    turn: Turn | None = None  # a car that will turn off the road
    stop: Stop | None = None  # a pedestrian that will stop (and maybe turn back)


@dataclass
class Turn:
    """A car's quarter turn off the road, to its right, starting at road position ``at_s``.

    On the arc the car drives at ``speed`` (m/s) with yaw rate ``speed / radius``: its heading
    offset (and so its velocity in road coordinates, (cos, sin) of the offset) swings by pi/2,
    after which it drives straight on, away from the road.
    """

    at_s: float
    radius: float
    speed: float
    turned: float = 0.0  # how much of the pi/2 it has turned so far
    heading: float | None = None  # its heading offset when the turn began (None: not yet)


@dataclass
class Stop:
    """A pedestrian standing still from time ``at`` for ``duration`` seconds.

    A pedestrian who ``turns_back`` rotates on the spot over the last half second of the stop
    and then walks the other way.
    """

    at: float
    duration: float
    turns_back: bool
    walk_speed: float = 0.0  # the along-road speed to resume with


TURN_GAP = 25.0  # m: a car in the ego lane turns only this far ahead (else it would be hit)
TURN_SECONDS = 0.5  # a pedestrian's turn on the spot
DRIVEWAY = 6.0  # m past the curb where a car that turned off parks


def _plan_manoeuvre(agent: Agent, m: Motion, scene: Scene, frames: int, ego_speed: float,
                    rng: np.random.Generator) -> None:
    """Give some moving road users a turn (cars) or a stop (pedestrians) within the sequence.

    A car's turn is placed where the ego camera will see it: the car starts turning at a time
    when it is 12-45 m ahead of the ego car, and early enough to finish in the sequence.
    """
    sec = scene.road.section
    duration = frames * DT
    if agent.cls in ("Car", "Van", "Truck") and m.speed_s != 0 and m.target_u is None:
        outer = (m.speed_s > 0 and m.u > (sec.lanes_right - 1) * sec.lane_width) or \
                (m.speed_s < 0 and m.u < -(sec.lanes_left - 1) * sec.lane_width)
        ahead = float(rng.uniform(12.0, 45.0))
        closing = m.speed_s - ego_speed  # how fast its distance ahead of the ego car grows
        when = (ahead - m.s) / closing if abs(closing) > 0.3 else -1.0
        if outer and 0.3 <= when <= duration - 2.5 and rng.random() < 0.5:
            m.turn = Turn(at_s=m.s + m.speed_s * when, radius=float(rng.uniform(6.0, 10.0)),
                          speed=float(min(abs(m.speed_s), rng.uniform(3.5, 6.0))))
    elif agent.cls == "Pedestrian" and m.speed_s != 0 and m.speed_u == 0 and rng.random() < 0.35:
        m.stop = Stop(at=float(rng.uniform(0.1, 0.5) * duration),
                      duration=float(rng.uniform(1.0, 3.0)), turns_back=bool(rng.random() < 0.5))


def _steer(m: Motion, ego_s: float, ego_u: float, section: CrossSection, t: float) -> None:
    """Update a turning car's or stopping pedestrian's velocity and heading for time ``t``."""
    lane_width = section.lane_width
    curb = section.road_edge(1 if m.u > 0 else -1)
    turn = m.turn
    if turn is not None and turn.turned < np.pi / 2:
        if turn.turned == 0.0:
            reached = (m.s - turn.at_s) * np.sign(m.speed_s) >= 0
            clear = abs(m.u - ego_u) >= lane_width / 2 or m.s - ego_s > TURN_GAP
            if reached and clear:
                turn.heading = m.heading_offset  # 0 along the road, pi oncoming
        if turn.heading is not None:
            # A right turn adds to the heading offset in road coordinates (u points right).
            turn.turned += min(turn.speed / turn.radius * DT, np.pi / 2 - turn.turned)
            m.heading_offset = float(turn.heading + turn.turned)
            m.speed_s = turn.speed * float(np.cos(m.heading_offset))
            m.speed_u = turn.speed * float(np.sin(m.heading_offset))
    elif turn is not None and abs(m.u) > curb + DRIVEWAY:
        m.speed_s = m.speed_u = 0.0  # turned into a driveway and parked there
        m.turn = None
    if m.stop is not None:
        stop = m.stop
        if stop.at <= t < stop.at + stop.duration:
            if m.speed_s:
                stop.walk_speed, m.speed_s = m.speed_s, 0.0
            into_turn = t - (stop.at + stop.duration - TURN_SECONDS)
            if stop.turns_back and into_turn >= 0:
                forward = 0.0 if stop.walk_speed > 0 else np.pi
                m.heading_offset = float(forward + np.pi * min(1.0, (into_turn + DT)
                                                                / TURN_SECONDS))
        elif t >= stop.at + stop.duration and stop.walk_speed:
            m.speed_s = -stop.walk_speed if stop.turns_back else stop.walk_speed
            m.heading_offset = 0.0 if m.speed_s > 0 else np.pi
            m.stop = None


def _motion_for(agent: Agent, scene: Scene, ego_speed: float, rng: np.random.Generator
                ) -> Motion:
    s, u = scene.road.locate(agent.X, agent.Z, 0.0, window=1e6)
    _, _, psi = scene.road.pose(s)
    offset = float((agent.psi - psi + np.pi) % (2 * np.pi) - np.pi)
    sec = scene.road.section
    on_road = -sec.lanes_left * sec.lane_width < u < sec.lanes_right * sec.lane_width
    forward = np.cos(offset) >= 0
    if agent.cls in ("Pedestrian",):
        if on_road:  # crossing
            return Motion(s, u, 0.0, float(np.sign(np.sin(offset)) * rng.uniform(1.0, 1.6)),
                          offset)
        if rng.random() < 0.25:
            return Motion(s, u, 0.0, 0.0, offset)
        return Motion(s, u, (1 if forward else -1) * rng.uniform(0.9, 1.7), 0.0,
                      0.0 if forward else np.pi)
    if agent.cls == "Cyclist":
        return Motion(s, u, (1 if forward else -1) * rng.uniform(3.0, 6.5), 0.0,
                      0.0 if forward else np.pi)
    if agent.cls == "Person_sitting" or not on_road:
        return Motion(s, u, 0.0, 0.0, offset)  # parked or seated
    if forward:
        # Same direction: some overtake the ego car, others drive at about its speed.
        v = ego_speed * rng.uniform(1.0, 1.5) if rng.random() < 0.5 else ego_speed * rng.uniform(
            0.85, 1.05)
        target = None
        if sec.lanes_right >= 2 and rng.random() < 0.35:  # changes lane on the way
            lane = int(np.clip(np.floor(u / sec.lane_width), 0, sec.lanes_right - 1))
            target = sec.lane_centre(1 - lane if lane <= 1 else lane - 1)
        return Motion(s, u, float(v), 0.0, 0.0, target)
    return Motion(s, u, -float(rng.uniform(7.0, 14.0)), 0.0, np.pi)


class TrackingWorld:
    """A street, its moving road users and the ego camera, stepped frame by frame."""

    def __init__(self, seed: int, sequence: int, frames: int, camera: Camera) -> None:
        rng = np.random.default_rng([seed, sequence])
        self.camera = camera
        self.ego_speed = float(rng.uniform(4.0, 11.0))
        section = sample_section(rng)
        length = frames * DT * self.ego_speed * 1.6 + 400.0
        road = sample_road(rng, section, s_start=-80.0, length=length)
        self.scene = Scene(road=road, look=sample_look(rng))
        add_scenery(self.scene, rng, -20.0, length - 120.0)
        self.ego_lane = 0
        self.ego_u = section.lane_centre(0)
        reach = frames * DT * self.ego_speed + 120.0
        for start in np.arange(-20.0, reach, 110.0):
            add_traffic(self.scene, rng, float(start), self.ego_lane, s_far=110.0)
        # Traffic in the ego lane just ahead of the ego car would be run into: keep a gap.
        agents = []
        for agent in self.scene.agents:
            s, u = road.locate(agent.X, agent.Z, 0.0, window=1e6)
            in_lane = abs(u - self.ego_u) < section.lane_width / 2 and agent.cls != "Pedestrian"
            if in_lane and -10.0 < s < 15.0:
                continue
            agents.append(agent)
        self.scene.agents = agents
        for track_id, agent in enumerate(self.scene.agents):
            agent.track_id = track_id
        self.motions = [_motion_for(a, self.scene, self.ego_speed, rng)
                        for a in self.scene.agents]
        manoeuvres = np.random.default_rng([seed, sequence, 1])
        for agent, motion in zip(self.scene.agents, self.motions, strict=True):
            _plan_manoeuvre(agent, motion, self.scene, frames, self.ego_speed, manoeuvres)
        self.wobble = (float(rng.uniform(0.05, 0.25)), float(rng.uniform(0.05, 0.2)),
                       float(rng.uniform(0, 2 * np.pi)))
        self.t = 0
        self.render_seed = (seed, sequence)

    def ego_pose(self) -> tuple[CameraPose, float]:
        amp, freq, phase = self.wobble
        s = self.t * DT * self.ego_speed
        u = self.ego_u + amp * np.sin(freq * self.t * DT * 2 * np.pi + phase)
        X, Z, psi = self.scene.road.pose(s, u)
        return CameraPose(float(X), float(Z), float(psi)), s

    def advance(self) -> None:
        """Move everything on by one frame."""
        self.t += 1
        road = self.scene.road
        ego_s = self.t * DT * self.ego_speed
        for agent, m in zip(self.scene.agents, self.motions, strict=True):
            _steer(m, ego_s, self.ego_u, road.section, self.t * DT)
            if m.speed_s == 0 and m.speed_u == 0:
                if m.stop is not None:  # standing, maybe turning on the spot
                    X, Z, psi = road.pose(m.s, m.u)
                    agent.psi = float(psi + m.heading_offset)
                continue
            same_lane = abs(m.u - self.ego_u) < road.section.lane_width / 2
            turning = m.turn is not None and m.turn.turned > 0
            if same_lane and m.speed_s > 0 and not turning and \
                    agent.cls not in ("Pedestrian", "Cyclist"):
                gap = m.s - ego_s
                if 0 < gap < 12.0:  # do not let the ego car run into it
                    m.speed_s = max(m.speed_s, self.ego_speed)
            if m.target_u is not None:  # a gentle lane change: 0.7 m/s sideways
                step = float(np.clip(m.target_u - m.u, -0.07, 0.07))
                m.u += step
                m.heading_offset = float(np.arctan2(step / DT, max(m.speed_s, 1.0)))
                if abs(m.target_u - m.u) < 1e-3:
                    m.target_u, m.heading_offset = None, 0.0
            m.s += m.speed_s * DT
            m.u += m.speed_u * DT
            edge = road.section.road_edge(1 if m.speed_u > 0 else -1) + 1.5
            if agent.cls == "Pedestrian" and m.speed_u and abs(m.u) > edge:
                # a crossing pedestrian reached the far sidewalk: walk along it
                m.speed_u, m.speed_s = 0.0, 1.2
                m.heading_offset = 0.0
            X, Z, psi = road.pose(m.s, m.u)
            agent.X, agent.Z = float(X), float(Z)
            agent.psi = float(psi + m.heading_offset)
            agent.phase = (agent.phase + np.hypot(m.speed_s, m.speed_u) * DT / STRIDE) % 1.0

    def frame(self) -> tuple[np.ndarray, list[LabelledObject], list[tuple]]:
        """Render the current frame: image, labelled objects, DontCare boxes."""
        pose, s = self.ego_pose()
        rng = np.random.default_rng([*self.render_seed, self.t])
        frame, drawn = self.scene.render(self.camera, pose, s, rng)
        objects, dontcare = frame_labels(frame.raster, drawn, self.scene, self.camera, pose)
        return frame.image, objects, dontcare


def truncation_level(truncated: float) -> int:
    """Tracking benchmark truncation: 0 none, 1 up to half outside the image, 2 more."""
    return 0 if truncated <= 0.0 else (1 if truncated <= 0.5 else 2)


def _tracking_rows(t: int, objects: list[LabelledObject], dontcare: list[tuple]) -> list[tuple]:
    rows = []
    for o in objects:
        kind = "Person" if o.cls == "Person_sitting" else o.cls
        rows.append((t, o.track_id, kind, truncation_level(o.truncated), o.occluded, o.alpha,
                     *o.box, *o.dims, *o.location, o.rotation_y))
    # KITTI tracking's DontCare placeholders (as in its own label_02 files).
    rows += [(t, -1, "DontCare", -1, -1, -10.0, *b, -1000.0, -1000.0, -1000.0, -10.0, -1.0, -1.0,
              -1.0) for b in dontcare]
    return rows


def _labels_from_rows(rows: list[tuple]) -> TrackingLabels:
    if not rows:
        return TrackingLabels.empty()
    cols = list(zip(*rows, strict=True))
    num = np.array([c for c in cols[5:]], dtype=np.float64).T
    return TrackingLabels(
        frame=np.array(cols[0], np.int64), track_id=np.array(cols[1], np.int64),
        type=np.array(cols[2], "<U14"), truncated=np.array(cols[3], np.int64),
        occluded=np.array(cols[4], np.int64), alpha=num[:, 0], bbox=num[:, 1:5],
        dimensions=num[:, 5:8], location=num[:, 8:11], rotation_y=num[:, 11])


def _renumber(labels: TrackingLabels) -> TrackingLabels:
    """Track ids 0, 1, 2 ... in order of first appearance (as KITTI numbers them)."""
    order = {}
    for tid in labels.track_id.tolist():
        if tid >= 0 and tid not in order:
            order[tid] = len(order)
    ids = np.array([order.get(t, -1) for t in labels.track_id.tolist()], np.int64)
    return TrackingLabels(labels.frame, ids, labels.type, labels.truncated, labels.occluded,
                          labels.alpha, labels.bbox, labels.dimensions, labels.location,
                          labels.rotation_y)


def tracking_sequence(seed: int, sequence: int, frames: int, camera: Camera,
                      images: bool = True):
    """Yield (frame index, image, rows) of one sequence."""
    world = TrackingWorld(seed, sequence, frames, camera)
    for t in range(frames):
        if t:
            world.advance()
        image, objects, dontcare = world.frame()
        yield t, image, _tracking_rows(t, objects, dontcare)


def _write_sequence(job: tuple[Path, int, int, int, Camera]) -> str:
    out, seed, sequence, frames, camera = job
    root = KittiTrackingRoot(out / "training")
    name = f"{sequence:04d}"
    rows = []
    for t, image, frame_rows in tracking_sequence(seed, sequence, frames, camera):
        write_png(root.image_path(name, t), image)
        rows += frame_rows
    write_tracking_labels(root.label_path(name), _renumber(_labels_from_rows(rows)))
    return name


def split_sequences(names: list[str], n_val: int | None = None) -> dict[str, list[str]]:
    """The last ``n_val`` sequences (default: a quarter, at least one) for validation.

    With a single sequence both splits name it (a seqmap must not be empty).
    """
    if len(names) == 1:
        return {"training_minus_val": names, "val": names}
    n_val = max(1, len(names) // 4) if n_val is None else n_val
    if not 1 <= n_val < len(names):
        raise RoadsightError(f"--val-sequences must be between 1 and {len(names) - 1} for "
                             f"{len(names)} sequences, not {n_val}")
    return {"training_minus_val": names[:-n_val], "val": names[-n_val:]}


def write_tracking_set(out: str | Path, sequences: int, frames: int, seed: int,
                       camera: Camera | None = None, workers: int = 1,
                       val_sequences: int | None = None) -> dict[str, list[str]]:
    """Write ``sequences`` sequences of ``frames`` frames; returns the split written.

    ``val_sequences``: how many of the last sequences form the val split (default a quarter).
    """
    if sequences < 1 or frames < 1:
        raise RoadsightError(f"--sequences and --frames must be at least 1, got {sequences}, "
                             f"{frames}")
    if workers < 1:
        raise RoadsightError(f"--workers must be at least 1, not {workers}")
    split_sequences([f"{k:04d}" for k in range(sequences)], val_sequences)  # check it first
    camera = camera or Camera.kitti()
    out = Path(out)
    (out / "training" / "label_02").mkdir(parents=True, exist_ok=True)
    jobs = [(out, seed, k, frames, camera) for k in range(sequences)]
    if workers == 1:
        names = [_write_sequence(j) for j in tqdm(jobs, desc="synth tracking", unit="seq")]
    else:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            names = list(tqdm(pool.imap(_write_sequence, jobs), total=len(jobs),
                              desc="synth tracking", unit="seq"))
    root = KittiTrackingRoot(out / "training")
    split = split_sequences(sorted(names), val_sequences)
    for name, seqs in split.items():
        write_seqmap(root.seqmap_path(name), [SeqmapEntry(s, 0, frames) for s in seqs])
    return split
