"""A scene: the road, its static scenery, the road users, and how to look at them.

Scenery and agents live in world coordinates (X, y down with the road at y = 0, Z); a camera
pose turns them into the camera frame that the renderer and the labels share. Keeping the
world separate from the camera is what lets the tracking sequences and the steering drive
move the camera through one persistent world.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from roadsight.synth.camera import Camera
from roadsight.synth.look import Look
from roadsight.synth.mesh import Mesh, concat, rotation_y
from roadsight.synth.raster import Layer
from roadsight.synth.render import SHADOW_DISTANCE, Frame, render_frame
from roadsight.synth.road import CameraPose, Road
from roadsight.synth.shapes import build

CHUNK = 40.0  # metres: scenery is merged into square cells of this size for drawing
CULL_DISTANCE = 170.0  # metres: scenery and agents farther than this are not drawn (fogged, tiny)


@dataclass
class Agent:
    """A labelled road user. (X, Z) is the centre of its footprint, psi its world heading.

    ``group`` ties pedestrians of one dense crowd together (they become one DontCare region);
    ``track_id`` is its identity over time (tracking sequences).
    """

    cls: str
    dims: tuple[float, float, float]  # h, w, ln
    variant: int  # which prototype shape of its class
    palette: np.ndarray  # (6, 3) slot colours, see shapes.sample_palette
    X: float
    Z: float
    psi: float
    phase: float = 0.0  # gait / pedal phase in [0, 1)
    group: int = -1
    track_id: int = -1
    detailed: bool = False  # the detailed look where its class has one (synth.car_look)

    def mesh(self) -> Mesh:
        """Its mesh in the object-local frame at the current animation phase."""
        return build(self.cls, self.dims, self.variant, self.palette, self.phase, self.detailed)

    def corners_local(self) -> np.ndarray:
        h, w, ln = self.dims
        return np.array([[x, y, z] for x in (-ln / 2, ln / 2) for y in (-h, 0.0)
                         for z in (-w / 2, w / 2)])


@dataclass
class Prop:
    """Unlabelled scenery (a building, tree, pole ...) in world coordinates.

    ``caster`` points (world) outline what throws a shadow; ``reach`` is a radius for culling.
    """

    mesh: Mesh
    caster: np.ndarray
    X: float
    Z: float
    reach: float


@dataclass
class _Cell:
    """Props of one scenery cell merged into one mesh (casters kept per prop)."""

    mesh: Mesh
    casters: list[np.ndarray]
    prop_X: np.ndarray
    prop_Z: np.ndarray
    X: float
    Z: float
    reach: float

    @classmethod
    def of(cls, props: list[Prop]) -> _Cell:
        px = np.array([p.X for p in props])
        pz = np.array([p.Z for p in props])
        X, Z = float(px.mean()), float(pz.mean())
        reach = float(max(np.hypot(p.X - X, p.Z - Z) + p.reach for p in props))
        keep = [i for i, p in enumerate(props) if len(p.caster)]
        return cls(concat([p.mesh for p in props]), [props[i].caster for i in keep], px[keep],
                   pz[keep], X, Z, reach)


@dataclass
class Scene:
    """Everything needed to render frames and labels."""

    road: Road
    look: Look
    props: list[Prop] = field(default_factory=list)
    agents: list[Agent] = field(default_factory=list)
    crosswalks: tuple[float, ...] = ()
    _cells: list[_Cell] = field(default_factory=list, init=False, repr=False)
    _cells_for: int = field(default=-1, init=False, repr=False)

    def cells(self) -> list[_Cell]:
        """Scenery merged per CHUNK x CHUNK cell: one transform per cell, not per prop."""
        if self._cells_for != len(self.props):
            groups: dict[tuple[int, int], list[Prop]] = {}
            for prop in self.props:
                groups.setdefault((int(prop.X // CHUNK), int(prop.Z // CHUNK)), []).append(prop)
            self._cells = [_Cell.of(members) for members in groups.values()]
            self._cells_for = len(self.props)
        return self._cells

    def world_to_camera(self, camera: Camera, pose: CameraPose) -> tuple[np.ndarray, np.ndarray]:
        """Rotation and translation mapping world (X, y, Z) to camera coordinates."""
        c, s = np.cos(pose.yaw), np.sin(pose.yaw)
        R = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        t = -R @ np.array([pose.X, 0.0, pose.Z]) + np.array([0.0, camera.mount_height, 0.0])
        return R, t

    def agent_pose_in_camera(self, agent: Agent, camera: Camera, pose: CameraPose):
        """KITTI location (bottom centre, camera coords) and rotation_y of an agent."""
        x, z = pose.to_camera(agent.X, agent.Z)
        return np.array([float(x), camera.mount_height, float(z)]), float(
            pose.heading_to_rotation_y(agent.psi))

    def render(self, camera: Camera, pose: CameraPose, s_cam: float, rng: np.random.Generator,
               agents: list[Agent] | None = None, image: bool = True,
               props: bool = True) -> tuple[Frame, list[Agent]]:
        """Render from ``pose``; returns the frame and the agents drawn (layer i = agent i).

        ``agents`` replaces the scene's road users (e.g. one alone, to check its mask);
        ``props=False`` leaves the scenery out; ``image=False`` computes labels only.
        """
        R, t = self.world_to_camera(camera, pose)
        layers, casters, drawn = [], [], []
        fwd = np.array([np.sin(pose.yaw), np.cos(pose.yaw)])
        for cell in self.cells() if props else ():
            d = np.array([cell.X - pose.X, cell.Z - pose.Z])
            if d @ fwd < -cell.reach - 5 or np.hypot(*d) > CULL_DISTANCE + cell.reach:
                continue
            layers.append(Layer(cell.mesh.transformed(R, t), -1))
            near = np.hypot(cell.prop_X - pose.X, cell.prop_Z - pose.Z) < SHADOW_DISTANCE + 30
            casters += [c @ R.T + t for c, keep in zip(cell.casters, near, strict=True) if keep]
        for agent in self.agents if agents is None else agents:
            d = np.array([agent.X - pose.X, agent.Z - pose.Z])
            if d @ fwd < -agent.dims[2] - 2 or np.hypot(*d) > CULL_DISTANCE:
                continue
            loc, ry = self.agent_pose_in_camera(agent, camera, pose)
            Ry = rotation_y(ry)
            layers.append(Layer(agent.mesh().transformed(Ry, loc), len(drawn)))
            casters.append(agent.corners_local() @ Ry.T + loc)
            drawn.append(agent)
        frame = render_frame(camera, pose, self.road, s_cam, self.look, layers, casters, rng,
                             self.crosswalks, image)
        return frame, drawn
