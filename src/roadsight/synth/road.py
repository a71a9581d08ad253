"""The road: a centreline of varying curvature and its cross-section.

World coordinates are a ground plane (X east, Z north, metres) with y down as in the camera;
a heading ``psi`` means the forward direction (sin psi, cos psi). Road coordinates are
``s`` (arc length along the centreline) and ``u`` (lateral offset, positive to the right of
the driving direction). The centreline is the divider between the two directions: lanes of
the ego direction lie at u > 0, oncoming lanes at u < 0 — traffic keeps right, as in KITTI's
Karlsruhe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadsight.core.errors import RoadsightError

STEP = 0.5  # metres between centreline samples


@dataclass(frozen=True)
class CrossSection:
    """Widths across the road, from the centreline outwards, each side separately (metres).

    lanes_right/lanes_left: number of driving lanes in/against the ego direction;
    parking_*: width of the parking strip outside the outer lane (0 = none);
    sidewalk_*: pavement width beyond the curb; setback_*: distance from the sidewalk's outer
    edge to the building line; verge_grass_*: whether the setback is grass (else paving);
    centre_solid: a solid (not dashed) line between the directions.
    """

    lane_width: float = 3.3
    lanes_right: int = 1
    lanes_left: int = 1
    parking_right: float = 2.2
    parking_left: float = 2.2
    sidewalk_right: float = 2.5
    sidewalk_left: float = 2.5
    setback_right: float = 1.5
    setback_left: float = 1.5
    verge_grass_right: bool = False
    verge_grass_left: bool = True
    centre_solid: bool = False
    edge_lines: bool = True

    def lane_centre(self, lane: int) -> float:
        """Lateral offset of lane ``lane``: 0, 1, ... to the right; -1, -2, ... oncoming."""
        if lane >= 0:
            if lane >= self.lanes_right:
                raise RoadsightError(f"lane {lane} does not exist (right lanes {self.lanes_right})")
            return (lane + 0.5) * self.lane_width
        if -lane > self.lanes_left:
            raise RoadsightError(f"lane {lane} does not exist (left lanes {self.lanes_left})")
        return (lane + 0.5) * self.lane_width

    def road_edge(self, side: int) -> float:
        """|u| of the curb on the right (side=+1) or left (side=-1)."""
        if side > 0:
            return self.lanes_right * self.lane_width + self.parking_right
        return self.lanes_left * self.lane_width + self.parking_left

    def parking_centre(self, side: int) -> float:
        """Signed u of the middle of a parking strip (falls back to just inside the curb)."""
        width = self.parking_right if side > 0 else self.parking_left
        return side * (self.road_edge(side) - max(width, 2.0) / 2)

    def sidewalk_centre(self, side: int) -> float:
        width = self.sidewalk_right if side > 0 else self.sidewalk_left
        return side * (self.road_edge(side) + width / 2)

    def building_line(self, side: int) -> float:
        """|u| where building fronts stand."""
        if side > 0:
            return self.road_edge(1) + self.sidewalk_right + self.setback_right
        return self.road_edge(-1) + self.sidewalk_left + self.setback_left


class Road:
    """A centreline sampled every ``STEP`` metres from s = s_start, with its cross-section."""

    def __init__(self, curvature: np.ndarray, section: CrossSection, s_start: float = 0.0,
                 origin: tuple[float, float] = (0.0, 0.0), heading: float = 0.0) -> None:
        self.section = section
        self.s = s_start + STEP * np.arange(len(curvature) + 1)
        psi = heading + np.concatenate([[0.0], np.cumsum(curvature) * STEP])
        mid = 0.5 * (psi[:-1] + psi[1:])
        self.X = origin[0] + np.concatenate([[0.0], np.cumsum(np.sin(mid)) * STEP])
        self.Z = origin[1] + np.concatenate([[0.0], np.cumsum(np.cos(mid)) * STEP])
        self.psi = psi
        self.curvature = np.concatenate([curvature, curvature[-1:]])

    @classmethod
    def constant(cls, curvature: float, section: CrossSection, length: float = 400.0,
                 s_start: float = -60.0) -> Road:
        """A road of one curvature; s = 0 passes through the world origin heading north."""
        n = int(length / STEP)
        road = cls(np.full(n, curvature), section, s_start=s_start, heading=curvature * s_start)
        x0, z0, _ = road.pose(0.0)
        road.X, road.Z = road.X - x0, road.Z - z0
        return road

    @property
    def length(self) -> float:
        return float(self.s[-1] - self.s[0])

    def pose(self, s: float | np.ndarray, u: float | np.ndarray = 0.0):
        """World (X, Z, heading) of road coordinates (s, u); s is clamped to the road."""
        psi = np.interp(s, self.s, self.psi)
        X = np.interp(s, self.s, self.X) + np.cos(psi) * u
        Z = np.interp(s, self.s, self.Z) - np.sin(psi) * u
        return X, Z, psi

    def curvature_at(self, s: float | np.ndarray):
        return np.interp(s, self.s, self.curvature)

    def locate(self, X: float, Z: float, s_guess: float, window: float = 30.0):
        """Road coordinates (s, u) of a world point near arc length ``s_guess``."""
        sel = (self.s >= s_guess - window) & (self.s <= s_guess + window)
        if not sel.any():
            sel = np.ones(len(self.s), bool)
        idx = np.flatnonzero(sel)
        d2 = (self.X[idx] - X) ** 2 + (self.Z[idx] - Z) ** 2
        i = idx[int(np.argmin(d2))]
        psi = self.psi[i]
        dx, dz = X - self.X[i], Z - self.Z[i]
        along = dx * np.sin(psi) + dz * np.cos(psi)
        lateral = dx * np.cos(psi) - dz * np.sin(psi)
        return float(self.s[i] + along), float(lateral)


@dataclass(frozen=True)
class CameraPose:
    """Where the camera stands in the world and where it looks (heading ``yaw``)."""

    X: float
    Z: float
    yaw: float

    def to_camera(self, X, Z):
        """World ground coordinates -> camera (x, z)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        dx, dz = np.asarray(X) - self.X, np.asarray(Z) - self.Z
        return c * dx - s * dz, s * dx + c * dz

    def heading_to_rotation_y(self, psi):
        """World heading -> KITTI rotation_y in this camera (heading (cos ry, -sin ry) in x, z)."""
        rel = np.asarray(psi) - self.yaw  # forward of camera is rel = 0 -> ry = -pi/2
        return wrap_angle(rel - np.pi / 2)


def wrap_angle(a):
    """Wrap to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
