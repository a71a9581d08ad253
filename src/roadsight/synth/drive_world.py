"""A drivable world for end-to-end steering: record it, or drive it in closed loop.

``SteeringWorld(seed)`` is one long road of varying curvature (straights, gentle and sharp
bends) through scenery, seen by a 320x160 camera like the Udacity simulator's, with the ego
car moved by a kinematic bicycle model. The same object serves two uses:

- recording (``steering_set.py``): an expert lane-following controller drives, with
  occasional drift-and-recover episodes and speed changes, and every step is logged;
- closed loop (``roadsight.drive``): a model looks at ``render_center()`` and calls
  ``step(steering, throttle)``; the returned :class:`DriveState` says how far the car is from
  its lane centre and whether it has left the lane.

Conventions (those of the Udacity simulator): ``steering`` in [-1, 1] is the front-wheel angle
divided by 25 degrees, positive turns right; ``throttle`` in [-1, 1] (negative brakes); speed
is reported in m/s and mph. Lateral offsets are metres, positive to the right of the lane
centre; ``heading_error`` is the car's heading minus the road's, radians, positive = right.

Example::

    world = SteeringWorld(seed=3)
    state = world.reset()
    for _ in range(300):
        image = world.render_center()          # (160, 320, 3) uint8 RGB
        state = world.step(model(image), throttle=0.3)
        if state.departed:
            break
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from roadsight.core.errors import RoadsightError
from roadsight.synth.camera import Camera
from roadsight.synth.layout import add_scenery
from roadsight.synth.look import sample_look
from roadsight.synth.road import STEP, CameraPose, CrossSection, Road, wrap_angle
from roadsight.synth.scene import Scene

MAX_WHEEL_ANGLE = np.radians(25.0)  # steering = +-1
WHEELBASE = 2.7  # metres
MPH = 0.44704  # m/s per mph
MAX_SPEED = 30 * MPH  # the simulator's top speed
SIDE_CAMERA_OFFSET = 0.8  # metres left/right of the centre camera
DT = 0.1  # seconds per step (the simulator logs at about 10 Hz)


def udacity_camera() -> Camera:
    """The simulator's 320x160 front camera: wide angle, horizon a little above the middle."""
    return Camera(width=320, height=160, fx=160.0, fy=160.0, cx=160.0, cy=68.0,
                  mount_height=1.4)


@dataclass(frozen=True)
class DriveState:
    """Where the ego car is, after a reset or a step."""

    s: float  # arc length along the road (m)
    lateral_offset: float  # from the lane centre, + right (m)
    heading_error: float  # car heading minus road heading, + right (rad)
    speed: float  # m/s
    steering: float  # last applied steering in [-1, 1]
    departed: bool  # the car's centre has left its lane
    distance: float  # metres driven since reset
    steps: int  # steps since reset

    @property
    def speed_mph(self) -> float:
        return self.speed / MPH


def _curvature_profile(rng: np.random.Generator, length: float) -> np.ndarray:
    """Straights and bends (radius 20-400 m) joined by smooth transitions (~clothoids)."""
    n = int(length / STEP)
    k = np.zeros(n)
    i = int(40 / STEP)  # start on a straight
    while i < n:
        sharp = rng.random() < 0.45
        seg = int((rng.uniform(25, 70) if sharp else rng.uniform(40, 180)) / STEP)
        if sharp or rng.random() < 0.5:
            radius = rng.uniform(20, 70) if sharp else rng.uniform(80, 400)
            k[i:i + seg] = rng.choice([-1, 1]) / radius
        i += seg
    ramp = int(15 / STEP)
    kernel = np.ones(ramp) / ramp
    return np.convolve(k, kernel, mode="same")


class SteeringWorld:
    """A long road with scenery and a bicycle-model ego car (see the module docstring).

    ``seed`` fixes the road, scenery and look; ``length`` is the road in metres (a step
    past ``end_s`` raises RoadsightError, so size it for the drive: about 13.5 m per second
    of driving at the top speed). ``camera`` defaults to :func:`udacity_camera`.
    ``expert_steering()`` gives the recording controller's command for the current state
    (useful as a teacher or to sanity-check a closed-loop harness).
    """

    def __init__(self, seed: int = 0, length: float = 3000.0, camera: Camera | None = None
                 ) -> None:
        if length < 200:
            raise RoadsightError(f"the road must be at least 200 m long, not {length}")
        rng = np.random.default_rng([seed, 7])
        self.seed = seed
        self.camera = camera or udacity_camera()
        section = CrossSection(
            lane_width=float(rng.uniform(3.4, 3.9)), lanes_right=1, lanes_left=1,
            parking_right=0.0, parking_left=0.0, sidewalk_right=float(rng.uniform(0.8, 1.6)),
            sidewalk_left=float(rng.uniform(0.8, 1.6)), setback_right=float(rng.uniform(2, 8)),
            setback_left=float(rng.uniform(2, 8)), verge_grass_right=True, verge_grass_left=True,
            centre_solid=bool(rng.random() < 0.3), edge_lines=True)
        self.road = Road(_curvature_profile(rng, length), section, s_start=-20.0)
        look = sample_look(rng)
        # Keep the steering world's weather mild: the recording should not be a fog bank.
        look = replace(look, fog_distance=max(look.fog_distance, 250.0))
        self.scene = Scene(road=self.road, look=look)
        add_scenery(self.scene, rng, -20.0, float(self.road.s[-1]))
        self.lane_centre = section.lane_centre(0)
        self.lane_half_width = section.lane_width / 2
        self.end_s = float(self.road.s[-1]) - 80.0
        self._render_rng = np.random.default_rng([seed, 8])
        self.reset()

    # ------------------------------------------------------------------ state and physics

    def reset(self, s: float = 0.0, offset: float = 0.0, heading_error: float = 0.0,
              speed: float = 8.0) -> DriveState:
        """Put the car at arc length ``s``, ``offset`` m right of its lane centre."""
        X, Z, psi = self.road.pose(s, self.lane_centre + offset)
        self.X, self.Z, self.yaw = float(X), float(Z), float(psi + heading_error)
        self.speed = float(speed)
        self.s = float(s)
        self.steering = 0.0
        self.distance = 0.0
        self.steps = 0
        return self.state()

    def state(self) -> DriveState:
        s, u = self.road.locate(self.X, self.Z, self.s)
        self.s = s
        offset = u - self.lane_centre
        _, _, psi = self.road.pose(s)
        return DriveState(s=s, lateral_offset=offset,
                          heading_error=float(wrap_angle(self.yaw - psi)), speed=self.speed,
                          steering=self.steering, departed=abs(offset) > self.lane_half_width,
                          distance=self.distance, steps=self.steps)

    def step(self, steering: float, throttle: float = 0.0, dt: float = DT) -> DriveState:
        """Advance ``dt`` seconds with this steering and throttle (bicycle model)."""
        if not np.isfinite(steering) or not np.isfinite(throttle):
            raise RoadsightError(f"steering and throttle must be finite, got {steering}, "
                                 f"{throttle}")
        self.steering = float(np.clip(steering, -1.0, 1.0))
        accel = 3.0 * float(np.clip(throttle, -1.0, 1.0)) - 0.02 * self.speed ** 1.5 / 2
        self.speed = float(np.clip(self.speed + accel * dt, 0.0, MAX_SPEED))
        delta = self.steering * MAX_WHEEL_ANGLE
        # Integrate in a few sub-steps so that tight bends at speed stay accurate.
        for _ in range(4):
            h = dt / 4
            self.yaw += self.speed / WHEELBASE * np.tan(delta) * h
            self.X += self.speed * np.sin(self.yaw) * h
            self.Z += self.speed * np.cos(self.yaw) * h
        self.distance += self.speed * dt
        self.steps += 1
        if self.s > self.end_s:
            raise RoadsightError(f"the car reached the end of the {self.road.length:.0f} m road")
        return self.state()

    # ------------------------------------------------------------------ rendering

    def pose(self, lateral: float = 0.0) -> CameraPose:
        """Camera pose of the car, shifted ``lateral`` m to its right (side cameras)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return CameraPose(self.X + c * lateral, self.Z - s * lateral, self.yaw)

    def render(self, camera: str = "center") -> np.ndarray:
        """(160, 320, 3) uint8 RGB image of the 'center', 'left' or 'right' camera."""
        lateral = {"center": 0.0, "left": -SIDE_CAMERA_OFFSET, "right": SIDE_CAMERA_OFFSET}
        if camera not in lateral:
            raise RoadsightError(f"camera must be center, left or right, not {camera!r}")
        frame, _ = self.scene.render(self.camera, self.pose(lateral[camera]), self.s,
                                     self._render_rng)
        return frame.image

    def render_center(self) -> np.ndarray:
        """(160, 320, 3) uint8 RGB image of the centre camera (what a driving model sees)."""
        return self.render("center")

    # ------------------------------------------------------------------ the expert

    def expert_steering(self, target_offset: float = 0.0, lookahead: float | None = None
                        ) -> float:
        """Pure-pursuit steering towards ``target_offset`` m right of the lane centre."""
        ld = lookahead if lookahead is not None else max(6.0, 0.9 * self.speed + 4.0)
        tx, tz, _ = self.road.pose(self.s + ld, self.lane_centre + target_offset)
        dx, dz = float(tx) - self.X, float(tz) - self.Z
        alpha = float(wrap_angle(np.arctan2(dx, dz) - self.yaw))
        delta = np.arctan2(2 * WHEELBASE * np.sin(alpha), np.hypot(dx, dz))
        return float(np.clip(delta / MAX_WHEEL_ANGLE, -1.0, 1.0))
