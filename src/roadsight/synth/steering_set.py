"""Udacity-simulator-like recordings: driving_log.csv + IMG/{center,left,right}_*.jpg.

An expert follows its lane with pure pursuit and a human-like lag; now and then it lets the
car drift towards the lane edge and then recovers sharply, and its target speed changes every
few seconds (slowing down for tight bends). The whole drive is simulated first (cheap, and
sequential by nature), then the frames are rendered — in parallel with ``workers`` — from the
logged poses; each frame's sensor noise comes from its own generator, so the files do not
depend on the number of workers.
"""

from __future__ import annotations

import io
import multiprocessing
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
from tqdm import tqdm

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import RoadsightError
from roadsight.formats.udacity import DrivingLogRow, udacity_image_name, write_driving_log
from roadsight.synth.drive_world import DT, MPH, SteeringWorld

CAMERAS = ("center", "left", "right")
START_TIME = datetime(2024, 6, 1, 12, 0, 0)


@dataclass(frozen=True)
class LoggedStep:
    """One row of the drive: the car's pose when the images were taken and the command."""

    X: float
    Z: float
    yaw: float
    s: float
    steering: float
    throttle: float
    brake: float
    speed_mph: float


def simulate_drive(world: SteeringWorld, frames: int, rng: np.random.Generator
                   ) -> list[LoggedStep]:
    """Drive ``frames`` steps with the expert (drift-and-recover episodes, speed changes)."""
    world.reset(s=0.0, offset=float(rng.normal(0, 0.2)), speed=float(rng.uniform(4, 8)))
    steps: list[LoggedStep] = []
    target_speed = rng.uniform(12, 28) * MPH
    next_speed_change = int(rng.integers(40, 150))
    mode, mode_left, drift_to = "follow", 0, 0.0
    steer = 0.0
    for i in range(frames):
        if i == next_speed_change:
            target_speed = rng.uniform(10, 30) * MPH
            next_speed_change = i + int(rng.integers(50, 150))
        if mode == "follow" and rng.random() < 1 / 120:
            mode, mode_left = "drift", int(rng.integers(12, 30))
            drift_to = float(rng.choice([-1, 1]) * rng.uniform(0.9, 1.5))
        elif mode != "follow" and mode_left <= 0:
            mode, mode_left = ("recover", int(rng.integers(10, 20))) if mode == "drift" else (
                "follow", 0)
        mode_left -= 1
        if mode == "drift":
            command = world.expert_steering(target_offset=drift_to, lookahead=25.0)
            gain = 0.25
        elif mode == "recover":
            command = world.expert_steering(target_offset=0.0, lookahead=6.0)
            gain = 0.7
        else:
            command = world.expert_steering()
            gain = 0.5
        steer = float(np.clip(steer + gain * (command - steer) + rng.normal(0, 0.01), -1, 1))
        # Slow down where the road bends: lateral acceleration at most ~2.5 m/s^2.
        k = float(np.abs(world.road.curvature_at(np.arange(world.s, world.s + 40, 5.0))).max())
        v_goal = min(target_speed, np.sqrt(2.5 / max(k, 1e-4)))
        control = float(np.clip(0.35 * (v_goal - world.speed), -1.0, 1.0))
        steps.append(LoggedStep(world.X, world.Z, world.yaw, world.s, round(steer, 4),
                                round(max(control, 0.0), 4), round(max(-control, 0.0), 4),
                                round(world.speed / MPH, 4)))
        world.step(steer, control)
    return steps


_WORLD: dict[int, SteeringWorld] = {}


def _world(seed: int, length: float) -> SteeringWorld:
    key = hash((seed, length))
    if key not in _WORLD:
        _WORLD.clear()
        _WORLD[key] = SteeringWorld(seed, length=length)
    return _WORLD[key]


def _jpeg(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="JPEG", quality=90)
    return buffer.getvalue()


def _render_one(job: tuple[Path, int, float, int, LoggedStep]) -> int:
    out, seed, length, index, step = job
    world = _world(seed, length)
    world.X, world.Z, world.yaw, world.s = step.X, step.Z, step.yaw, step.s
    world._render_rng = np.random.default_rng([seed, index, 9])
    when = START_TIME + timedelta(seconds=index * DT)
    for camera in CAMERAS:
        atomic_write_bytes(out / "IMG" / udacity_image_name(camera, when),
                           _jpeg(world.render(camera)))
    return index


def road_length_for(frames: int) -> float:
    """Road needed for ``frames`` steps at the top speed, plus the view distance."""
    return max(400.0, frames * DT * 13.5 + 200.0)


def write_steering_set(out: str | Path, frames: int, seed: int, workers: int = 1) -> Path:
    """Simulate and write a recording of ``frames`` rows to ``out``; returns the csv path."""
    if frames < 1:
        raise RoadsightError(f"--frames must be at least 1, not {frames}")
    if workers < 1:
        raise RoadsightError(f"--workers must be at least 1, not {workers}")
    out = Path(out)
    (out / "IMG").mkdir(parents=True, exist_ok=True)
    length = road_length_for(frames)
    steps = simulate_drive(_world(seed, length), frames, np.random.default_rng([seed, 10]))
    jobs = [(out, seed, length, i, step) for i, step in enumerate(steps)]
    if workers == 1:
        for _ in tqdm(map(_render_one, jobs), total=frames, desc="synth steering", unit="frame"):
            pass
    else:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            for _ in tqdm(pool.imap_unordered(_render_one, jobs, chunksize=8), total=frames,
                          desc="synth steering", unit="frame"):
                pass
    rows = []
    for i, step in enumerate(steps):
        when = START_TIME + timedelta(seconds=i * DT)
        names = [f"IMG/{udacity_image_name(c, when)}" for c in CAMERAS]
        rows.append(DrivingLogRow(*names, step.steering, step.throttle, step.brake,
                                  step.speed_mph))
    csv_path = out / "driving_log.csv"
    write_driving_log(csv_path, rows)
    return csv_path
