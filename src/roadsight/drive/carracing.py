"""Closed-loop driving offline: gymnasium CarRacing-v3 (``specs/carracing.md``).

- ``PurePursuitExpert`` drives from the privileged state (centre line, car pose) and labels
  demonstrations; ``collect`` records them in the Udacity log format (so the whole chapter-5
  pipeline trains on them unchanged), with recovery data: for short stretches the executed
  steering is perturbed while the label stays the expert's correction.
- ``drive_episode`` runs any steering model from pixels only (the bottom status bar, which
  draws the true speed and steering, is cropped by the model's backbone) and measures return,
  tile completion, laps, off-road events, interventions / autonomy, cross-track error and
  steering smoothness. The model's throttle t maps to gas = max(t, 0), brake = max(-t, 0).
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import RoadsightError
from roadsight.formats.udacity import DrivingLogRow, udacity_image_name, write_driving_log
from roadsight.metrics.steering import smoothness

FPS = 50
ZOOM_FRAMES = 50  # the first frames zoom in: not driving data
ROAD_HALF_WIDTH = 40 / 6
AUTONOMY_PENALTY_S = 6.0  # PilotNet: each intervention counts as 6 s of human driving
OFF_ROAD_INTERVENTION_STEPS = 50  # 1 s off the road -> reset to the centre line
# 2 s without moving on along the centre line -> reset too: a model that lost the road can
# circle or weave along its edge at walking pace, touching a tile now and then (so never 1 s
# fully off it), for the rest of the episode; a safety driver takes over there. Driving at
# any useful speed passes a centre-line point (~3.5 units) every few steps. (Progress, not
# new tiles: after a missed tile the car must still be able to drive on to finish the lap.)
STALL_INTERVENTION_STEPS = 100


def make_env(max_steps: int = 1000):
    """Headless CarRacing-v3 with ``max_steps`` as the time limit."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    try:
        import gymnasium as gym
    except ImportError:
        raise RoadsightError("CarRacing needs gymnasium with Box2D: pip install "
                             "'gymnasium[box2d]'") from None
    try:
        return gym.make("CarRacing-v3", render_mode="rgb_array", max_episode_steps=max_steps)
    except Exception as problem:  # gymnasium raises DependencyNotInstalled and others
        raise RoadsightError(f"cannot create CarRacing-v3 ({problem})") from None


def centre_line(env) -> np.ndarray:
    """``(n, 2)`` centre-line points of the current track, in driving order."""
    return np.array([(t[2], t[3]) for t in env.unwrapped.track], dtype=np.float64)


def car_pose(env) -> tuple[np.ndarray, float, float]:
    """(position, heading angle, speed) of the car."""
    hull = env.unwrapped.car.hull
    velocity = hull.linearVelocity
    return (np.array([hull.position[0], hull.position[1]]), float(hull.angle),
            float(math.hypot(velocity[0], velocity[1])))


def cross_track_error(points: np.ndarray, position: np.ndarray) -> tuple[float, int]:
    """(distance to the nearest centre-line segment, index of its first point)."""
    a, b = points, np.roll(points, -1, axis=0)
    ab = b - a
    t = np.clip(((position - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-9), 0, 1)
    distance = np.linalg.norm(a + t[:, None] * ab - position, axis=1)
    i = int(np.argmin(distance))
    return float(distance[i]), i


@dataclass
class PurePursuitExpert:
    """Geometric pure pursuit towards a centre-line point that moves further ahead with speed;
    slows down where the track further ahead bends away.

    The command is the front-wheel angle pure pursuit asks for, ``atan(2 L sin(a) / d)``
    (CarRacing's steer is the wheels' target angle in radians; the joint stops at +-0.4).
    A plain ``gain * a`` on the heading error saturated at +-1 half of the time: a jittery
    expert (step-to-step steering std 0.125, 897.8 +- 2.6 return on seeds 1000-1004). This one
    returns 916.2 +- 2.7 there (smoothness 0.030; 923.7 +- 2.6 with ``curve_points`` 9, 921.7 +-
    6.1 on seeds 1000-1019). Its gain of 3 on the geometric angle drives
    as well as 1.5 (915.0) but gives labels of a useful size: a model trained with MSE shrinks
    its steering towards 0, and with gain 1.5 (labels mostly inside the joint's +-0.4) the same
    base CNN under-steered and returned 217 +- 213 on those seeds, with gain 3 530 +- 223.
    """

    lookahead: int = 4  # centre-line points ahead at standstill (points are ~3.5 units apart)
    lookahead_per_speed: float = 0.05  # extra points per unit of speed
    gain: float = 3.0  # on the geometric wheel angle (see above)
    wheelbase: float = 3.24  # front to rear axle (car_dynamics WHEELPOS, 162 x SIZE 0.02)
    speed: float = 85.0  # target speed on straights (Box2D units / s)
    curve_speed: float = 50.0  # target speed in sharp curves
    # How far ahead the curve that sets the speed is looked for: 9 points (~31 units) stay
    # inside the camera's view (~37 units ahead of the car), so a model can see why the expert
    # brakes. At 18 points it braked for curves no frame shows, and the Base CNN did not brake
    # (916.2 +- 2.7 expert return on seeds 1000-1004; 923.7 +- 2.6 with 9).
    curve_points: int = 9

    def action(self, env) -> np.ndarray:
        points = centre_line(env)
        position, angle, speed = car_pose(env)
        _, i = cross_track_error(points, position)
        ahead = round(self.lookahead + self.lookahead_per_speed * speed)
        forward = np.array([-math.sin(angle), math.cos(angle)])
        right = np.array([math.cos(angle), math.sin(angle)])
        d = points[(i + ahead) % len(points)] - position
        alpha = math.atan2(float(d @ right), float(d @ forward))
        distance = max(float(np.linalg.norm(d)), 1e-3)
        wheel_angle = math.atan2(2 * self.wheelbase * math.sin(alpha), distance)
        steer = float(np.clip(self.gain * wheel_angle, -1.0, 1.0))
        far = points[(i + self.curve_points) % len(points)] - position
        curve = abs(math.atan2(float(far @ right), float(far @ forward)))
        wanted = self.speed - (self.speed - self.curve_speed) * min(curve / 0.6, 1.0)
        gas = float(np.clip(0.1 * (wanted - speed), 0.0, 1.0))
        brake = float(np.clip(0.05 * (speed - wanted - 5.0), 0.0, 0.8))
        return np.array([steer, gas, brake])


@dataclass
class EpisodeStats:
    """What one closed-loop episode measured."""

    seed: int
    steps: int
    return_at_limit: float  # reward summed over the first ``limit`` steps
    completion_at_limit: float  # fraction of tiles visited by then
    completion: float  # at the end of the episode
    lap_finished: bool
    off_road_events: int
    interventions: int
    mean_abs_cte: float
    steering_smoothness: float
    frames: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def autonomy(self) -> float:
        elapsed = self.steps / FPS
        return max(0.0, 1.0 - AUTONOMY_PENALTY_S * self.interventions / elapsed) * 100.0


def _on_road(env) -> bool:
    return any(len(w.tiles) > 0 for w in env.unwrapped.car.wheels)


def _reset_to_centre(env, points: np.ndarray, index: int) -> None:
    """An intervention: put the car back on the centre line, facing along the track."""
    from gymnasium.envs.box2d.car_dynamics import Car

    u = env.unwrapped
    a, b = points[index], points[(index + 1) % len(points)]
    heading = math.atan2(b[1] - a[1], b[0] - a[0]) - math.pi / 2
    u.car.destroy()
    u.car = Car(u.world, heading, float(a[0]), float(a[1]))


def drive_episode(env, seed: int, policy, limit: int = 1000, max_steps: int = 2000,
                  keep_frames: bool = False, intervene: bool = True) -> EpisodeStats:
    """Run ``policy(observation, env) -> action`` from a fresh track; see the module doc."""
    observation, _ = env.reset(seed=seed)
    for _ in range(ZOOM_FRAMES):
        observation, *_ = env.step(np.zeros(3))
    u = env.unwrapped
    points = centre_line(env)
    total = total_at_limit = 0.0
    completion_at_limit = 0.0
    steer_history, ctes, frames = [], [], []
    off_steps = off_events = interventions = 0
    reached, stalled = cross_track_error(points, car_pose(env)[0])[1], 0
    lap = False
    steps = 0
    for steps in range(1, max_steps + 1):
        action = np.asarray(policy(observation, env), dtype=np.float64)
        steer_history.append(action[0])
        observation, reward, terminated, _, info = env.step(action)
        total += reward
        if steps <= limit:
            total_at_limit = total
            completion_at_limit = u.tile_visited_count / len(u.track)
        cte, index = cross_track_error(points, car_pose(env)[0])
        ctes.append(cte)
        if keep_frames and steps % 2 == 0:
            frames.append(observation)
        if _on_road(env):
            off_steps = 0
        else:
            off_events += off_steps == 0
            off_steps += 1
        if 0 < (index - reached) % len(points) < len(points) // 2:  # forward, not backward
            reached, stalled = index, 0
        else:
            stalled += 1
        if intervene and (off_steps >= OFF_ROAD_INTERVENTION_STEPS
                          or stalled >= STALL_INTERVENTION_STEPS):
            interventions += 1
            off_steps = stalled = 0
            _reset_to_centre(env, points, index)
            reached = index
        if terminated:
            lap = bool(info.get("lap_finished", False))
            break
    return EpisodeStats(seed=seed, steps=steps, return_at_limit=total_at_limit,
                        completion_at_limit=completion_at_limit,
                        completion=u.tile_visited_count / len(u.track), lap_finished=lap,
                        off_road_events=off_events, interventions=interventions,
                        mean_abs_cte=float(np.mean(ctes)) if ctes else 0.0,
                        steering_smoothness=smoothness(np.array(steer_history)),
                        frames=frames)


def model_policy(model):
    """Pixels -> action for a chapter-5 model (stateful: call ``model.reset()`` per episode)."""

    def policy(observation: np.ndarray, env) -> np.ndarray:
        steering, throttle = model.step(observation)
        return np.array([np.clip(steering, -1, 1), np.clip(max(throttle, 0.0), 0, 1),
                         np.clip(max(-throttle, 0.0), 0, 1)])

    return policy


Policy = Callable[[np.ndarray, Any], np.ndarray]


class _Recorder:
    """The collection policy: saves each frame with the expert's label and executes the
    label, a pushed-off steering (recovery perturbation) or, with a ``driver``, the driver's
    action (DAgger: the frames come from the states the learner visits, the labels stay the
    expert's)."""

    def __init__(self, out_dir: Path, expert: PurePursuitExpert, recovery: float,
                 rng: np.random.Generator, rows: list[DrivingLogRow], start: datetime,
                 driver: Policy | None = None, beta: float = 0.0) -> None:
        self.out_dir, self.expert, self.recovery, self.rng = out_dir, expert, recovery, rng
        self.rows, self.start = rows, start
        self.driver, self.beta = driver, beta
        self.step = 0
        self.push_left, self.push = 0, 0.0

    def __call__(self, observation: np.ndarray, env) -> np.ndarray:
        from PIL import Image

        label = self.expert.action(env)
        self.step += 1
        stamp = udacity_image_name("center", self.start + timedelta(seconds=self.step / FPS))
        name = stamp.replace(".jpg", ".png")  # lossless: the frames are tiny
        buffer = io.BytesIO()
        Image.fromarray(observation).save(buffer, format="PNG")
        atomic_write_bytes(self.out_dir / "IMG" / name, buffer.getvalue())
        path = f"IMG/{name}"
        self.rows.append(DrivingLogRow(path, path, path, float(label[0]),
                                       float(label[1] - label[2]), float(label[2]),
                                       car_pose(env)[2]))
        executed = label.copy()
        if self.driver is not None:
            # Asked every step, even when the expert's action runs: a recurrent driver's state
            # must follow every frame.
            driven = np.asarray(self.driver(observation, env), dtype=np.float64)
            if self.rng.random() >= self.beta:
                executed = driven
        if self.push_left == 0 and self.rng.random() < self.recovery:
            self.push_left = int(self.rng.integers(5, 21))
            self.push = float(self.rng.uniform(-0.8, 0.8))
        if self.push_left:
            self.push_left -= 1
            executed[0] = float(np.clip(executed[0] + self.push, -1, 1))
        return executed


def collect(out_dir: str | Path, seeds: list[int], steps: int = 1000,
            expert: PurePursuitExpert | None = None, recovery: float = 0.02,
            seed: int = 0, progress: bool = True, driver: Policy | None = None,
            reset_driver: Callable[[], None] | None = None, beta: float = 0.0,
            start: datetime = datetime(2024, 1, 1)) -> list[EpisodeStats]:
    """Record expert demonstrations as ``out_dir/driving_log.csv`` + ``IMG/`` (one recording
    per track: the file-name timestamps of two episodes are an hour apart, the first at
    ``start``).

    With probability ``recovery`` per step a perturbation of 5-20 steps starts, during which
    the executed steering is pushed off by up to +-0.8 while the *label* stays the expert's
    action: the model sees the car leaving the centre line and learns the way back.

    With a ``driver`` (``model_policy(model)``; ``reset_driver`` starts each track, e.g.
    ``model.reset``) the car executes the driver's action, or the expert's with probability
    ``beta`` per step, while every label is still the expert's: DAgger's data. The stats are
    then the driver's own driving on these tracks (interventions included).
    """
    from tqdm import tqdm

    if steps < 1:
        # Checked before the environment or any file exists: zero steps would record an
        # empty log and divide by zero elapsed time in the autonomy score.
        raise RoadsightError(f"steps per track must be at least 1, not {steps}")
    if not 0.0 <= beta <= 1.0:
        raise RoadsightError(f"beta is a probability in [0, 1], not {beta}")
    expert = expert or PurePursuitExpert()
    out_dir = Path(out_dir)
    rng = np.random.default_rng(seed)
    env = make_env(max_steps=steps + ZOOM_FRAMES)
    rows: list[DrivingLogRow] = []
    stats = []
    for episode, track_seed in enumerate(tqdm(seeds, desc="collect", disable=not progress,
                                              leave=False)):
        if reset_driver is not None:
            reset_driver()
        recorder = _Recorder(out_dir, expert, recovery, rng, rows,
                             start + timedelta(hours=episode), driver, beta)
        stats.append(drive_episode(env, track_seed, recorder, limit=steps, max_steps=steps))
    env.close()
    write_driving_log(out_dir / "driving_log.csv", rows)
    return stats


def save_gif(path: str | Path, frames: list[np.ndarray], fps: int = 25, scale: int = 1) -> None:
    """An episode as an animated GIF (no video codec needed; a report embeds it as is),
    each frame enlarged ``scale`` times (96x96 observations are tiny on a page)."""
    from roadsight.report.video import write_gif

    if frames:
        write_gif((np.repeat(np.repeat(f, scale, 0), scale, 1) for f in frames), path, fps)


def summarize(stats: list[EpisodeStats]) -> dict[str, float]:
    """Mean (and std of the return) over episodes, for the report table."""
    returns = np.array([s.return_at_limit for s in stats])
    return {
        "episodes": len(stats),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "completion_at_1000": float(np.mean([s.completion_at_limit for s in stats])),
        "completion_at_end": float(np.mean([s.completion for s in stats])),
        "laps": int(sum(s.lap_finished for s in stats)),
        "off_road_events": float(np.mean([s.off_road_events for s in stats])),
        "interventions": float(np.mean([s.interventions for s in stats])),
        "autonomy_pct": float(np.mean([s.autonomy for s in stats])),
        "mean_abs_cte": float(np.mean([s.mean_abs_cte for s in stats])),
        "steering_smoothness": float(np.mean([s.steering_smoothness for s in stats])),
    }


def default_config():
    """Training defaults for CarRacing demonstrations: the packaged
    ``configs/drive/carracing.yaml`` (one source; its comments say why each value)."""
    from roadsight.core.config import load_config
    from roadsight.drive.config import DriveConfig

    return load_config(DriveConfig, Path(__file__).resolve().parents[1] / "configs" / "drive"
                       / "carracing.yaml")


def parse_seeds(text: str) -> list[int]:
    """``1000-1019`` or ``1,5,7`` (or a mix) -> seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part.strip()[1:]:
                a, b = part.split("-", 1)
                seeds.extend(range(int(a), int(b) + 1))
            elif part.strip():
                seeds.append(int(part))
    except ValueError:
        raise RoadsightError(f"--seeds {text!r}: expected e.g. 1000-1019 or 1,2,3") from None
    if not seeds:
        raise RoadsightError(f"--seeds {text!r}: no seeds")
    return seeds
