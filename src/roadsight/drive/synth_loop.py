"""Closed-loop lane keeping in the synthetic world (``roadsight.synth.drive_world``).

The model sees only ``render_center()`` (the same 320x160 camera as the recordings it was
trained on) and its steering moves the car; speed is held by the simulator server's PI loop
so that models are compared on steering alone. Leaving the lane is a departure: it is counted
and the car is put back on the lane centre at the same arc length (an intervention), the
model's state reset, and the drive goes on. Reported: lane departures per km, mean |lateral
offset| (m), steering smoothness.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from roadsight.drive.serve import PIController
from roadsight.metrics.steering import smoothness

MPH = 0.44704


@dataclass(frozen=True)
class LaneKeepingStats:
    seed: int
    steps: int
    distance_m: float
    departures: int
    mean_abs_offset_m: float
    steering_smoothness: float

    @property
    def departures_per_km(self) -> float:
        return self.departures / max(self.distance_m / 1000.0, 1e-9)

    def to_json_dict(self) -> dict[str, float | int]:
        return {"seed": self.seed, "steps": self.steps, "distance_m": self.distance_m,
                "departures": self.departures, "departures_per_km": self.departures_per_km,
                "mean_abs_offset_m": self.mean_abs_offset_m,
                "steering_smoothness": self.steering_smoothness}


def drive_lane(seed: int, steer: Callable[[np.ndarray, object], float],
               reset: Callable[[], None] = lambda: None, steps: int = 300,
               speed_mph: float = 15.0, progress: bool = False) -> LaneKeepingStats:
    """Drive ``steps`` steps on the unseen road ``seed`` with ``steer(image, world)``."""
    from tqdm import tqdm

    from roadsight.synth.drive_world import DT, SteeringWorld

    world = SteeringWorld(seed=seed, length=max(400.0, steps * DT * 13.5 + 200.0))
    pi = PIController(set_speed=speed_mph * MPH, kp=0.5, ki=0.01)
    state = world.reset(speed=speed_mph * MPH)
    reset()
    offsets, commands, departures = [], [], 0
    for _ in tqdm(range(steps), desc=f"lane keeping (road {seed})", disable=not progress,
                  leave=False):
        command = float(steer(world.render_center(), world))
        commands.append(command)
        state = world.step(command, float(np.clip(pi.update(state.speed), -1, 1)))
        offsets.append(abs(state.lateral_offset))
        if state.departed:
            departures += 1
            distance = state.distance
            state = world.reset(s=state.s, speed=state.speed)
            world.distance = distance
            reset()
    return LaneKeepingStats(seed=seed, steps=steps, distance_m=float(state.distance),
                            departures=departures, mean_abs_offset_m=float(np.mean(offsets)),
                            steering_smoothness=smoothness(np.array(commands)))


def model_driver(model) -> tuple[Callable[[np.ndarray, object], float], Callable[[], None]]:
    """(steer, reset) for a chapter-5 model: pixels only, its own recurrent state."""
    return (lambda image, world: model.step(image)[0]), model.reset


def expert_driver() -> tuple[Callable[[np.ndarray, object], float], Callable[[], None]]:
    """The world's privileged pure-pursuit controller (the recordings' teacher)."""
    return (lambda image, world: world.expert_steering()), (lambda: None)
