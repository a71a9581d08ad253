"""Procedural street layouts: the road, its scenery, and who is where on it.

The mix is tuned towards KITTI's object statistics (about 4 labelled cars, 0.6 pedestrians,
0.2 cyclists and 1.5 DontCare regions per frame): rows of parked cars along the curbs give
the occlusion and border truncation KITTI is full of, moving traffic in both directions gives
the far, small cars, and sidewalks carry pedestrians, the occasional crowd and a cyclist.
Placement keeps road users from overlapping: every strip of the road (a lane, a parking strip,
a sidewalk) keeps its own list of occupied arc-length intervals.
"""

from __future__ import annotations

import numpy as np

from roadsight.synth import scenery
from roadsight.synth.look import sample_look
from roadsight.synth.road import CrossSection, Road
from roadsight.synth.scene import Agent, Scene
from roadsight.synth.shapes import N_VARIANTS, sample_dimensions, sample_palette


def sample_section(rng: np.random.Generator) -> CrossSection:
    """A residential street, an avenue, or a country road."""
    kind = rng.choice(["residential", "avenue", "country"], p=[0.55, 0.3, 0.15])
    if kind == "residential":
        return CrossSection(
            lane_width=float(rng.uniform(2.8, 3.3)), lanes_right=1, lanes_left=1,
            parking_right=2.2 if rng.random() < 0.85 else 0.0,
            parking_left=2.2 if rng.random() < 0.75 else 0.0,
            sidewalk_right=float(rng.uniform(1.8, 3.5)), sidewalk_left=float(rng.uniform(1.8, 3.5)),
            setback_right=float(rng.uniform(0.0, 4.0)), setback_left=float(rng.uniform(0.0, 4.0)),
            verge_grass_right=bool(rng.random() < 0.4), verge_grass_left=bool(rng.random() < 0.4),
            centre_solid=False, edge_lines=bool(rng.random() < 0.3))
    if kind == "avenue":
        return CrossSection(
            lane_width=float(rng.uniform(3.0, 3.6)), lanes_right=int(rng.integers(1, 3)),
            lanes_left=int(rng.integers(1, 3)),
            parking_right=2.3 if rng.random() < 0.6 else 0.0,
            parking_left=2.3 if rng.random() < 0.5 else 0.0,
            sidewalk_right=float(rng.uniform(2.5, 5.0)), sidewalk_left=float(rng.uniform(2.5, 5.0)),
            setback_right=float(rng.uniform(0.0, 3.0)), setback_left=float(rng.uniform(0.0, 3.0)),
            verge_grass_right=bool(rng.random() < 0.3), verge_grass_left=bool(rng.random() < 0.3),
            centre_solid=bool(rng.random() < 0.5), edge_lines=True)
    return CrossSection(
        lane_width=float(rng.uniform(3.2, 3.7)), lanes_right=1, lanes_left=1, parking_right=0.0,
        parking_left=0.0, sidewalk_right=float(rng.uniform(0.8, 1.5)),
        sidewalk_left=float(rng.uniform(0.8, 1.5)), setback_right=float(rng.uniform(3.0, 12.0)),
        setback_left=float(rng.uniform(3.0, 12.0)), verge_grass_right=True, verge_grass_left=True,
        centre_solid=bool(rng.random() < 0.3), edge_lines=True)


def sample_road(rng: np.random.Generator, section: CrossSection, s_start: float = -60.0,
                length: float = 420.0) -> Road:
    """Straight (40%) or gently curved road; the object benchmark sees one view per scene."""
    k = 0.0 if rng.random() < 0.4 else float(rng.choice([-1, 1]) * rng.uniform(1 / 900, 1 / 180))
    return Road.constant(k, section, length=length, s_start=s_start)


def add_scenery(scene: Scene, rng: np.random.Generator, s0: float, s1: float) -> None:
    """Buildings or greenery on both sides, lamps, signs, trees, bins between s0 and s1."""
    road, sec = scene.road, scene.road.section
    for side in (-1, 1):
        line = sec.building_line(side)
        urban = rng.random() < (0.8 if sec.lanes_left + sec.lanes_right <= 4 and sec.parking_right
                                else 0.45)
        s = s0 + rng.uniform(-5, 5)
        while s < s1:
            if urban and rng.random() < 0.85:
                length = float(rng.uniform(8.0, 28.0))
                u = side * (line + rng.uniform(0, 1.5))
                scene.props.append(scenery.building(road, s + length / 2, u, side, length, rng))
                s += length + (rng.uniform(0.0, 6.0) if rng.random() < 0.5 else 0.0)
            else:
                length = float(rng.uniform(6.0, 20.0))
                u = side * (line - 0.3)
                pick = rng.random()
                if pick < 0.45:
                    scene.props.append(scenery.hedge(road, s + length / 2, u, length, rng))
                elif pick < 0.7:
                    scene.props.append(scenery.wall(road, s + length / 2, u, length, rng))
                for t in np.arange(s + 2, s + length, rng.uniform(5, 10)):
                    scene.props.append(scenery.tree(road, float(t), side * (line + rng.uniform(
                        1, 6)), rng))
                s += length
        # Street furniture on the sidewalk's outer half and at the curb.
        walk = sec.sidewalk_right if side > 0 else sec.sidewalk_left
        curb = side * (sec.road_edge(side) + 0.4)
        spacing = rng.uniform(22, 40)
        for t in np.arange(s0 + rng.uniform(0, spacing), s1, spacing):
            scene.props.append(scenery.street_lamp(road, float(t), curb, -side, rng))
        if rng.random() < 0.6:
            for t in np.arange(s0 + rng.uniform(0, 20), s1, rng.uniform(9, 20)):
                scene.props.append(scenery.tree(road, float(t), curb + side * 0.3, rng))
        for _ in range(int(rng.integers(0, 4))):
            scene.props.append(scenery.sign(road, float(rng.uniform(s0, s1)), curb, rng))
        for _ in range(int(rng.integers(0, 5))):
            scene.props.append(scenery.bin_or_bollard(
                road, float(rng.uniform(s0, s1)), side * (sec.road_edge(side) + rng.uniform(
                    0.5, max(walk, 0.6))), rng))
    for side in (-1, 1):  # far woods and hills behind everything
        for t in np.arange(s0, s1 + 200, 60.0):
            scene.props.append(scenery.treeline(road, float(t), side * rng.uniform(40, 90), 60.0,
                                                rng))


class Occupancy:
    """Occupied arc-length intervals per road strip, so that road users do not overlap."""

    def __init__(self) -> None:
        self.taken: dict[str, list[tuple[float, float]]] = {}

    def claim(self, strip: str, s: float, half: float, gap: float = 0.6) -> bool:
        spans = self.taken.setdefault(strip, [])
        lo, hi = s - half - gap, s + half + gap
        if any(lo < b and a < hi for a, b in spans):
            return False
        spans.append((lo, hi))
        return True


def _agent(cls: str, rng: np.random.Generator, road: Road, s: float, u: float, psi_offset: float,
           group: int = -1) -> Agent:
    dims = sample_dimensions(cls, rng)
    X, Z, psi = road.pose(s, u)
    return Agent(cls, dims, int(rng.integers(N_VARIANTS)), sample_palette(cls, rng), float(X),
                 float(Z), float(psi + psi_offset), float(rng.random()), group)


def add_traffic(scene: Scene, rng: np.random.Generator, ego_s: float, ego_lane: int,
                s_far: float = 120.0) -> None:
    """Parked and moving vehicles, pedestrians, crowds and cyclists around the ego at ego_s."""
    road, sec = scene.road, scene.road.section
    occ = Occupancy()
    occ.claim(f"lane{ego_lane}", ego_s, 2.5, gap=3.0)
    # Parked vehicles in the parking strips (or, without one, half on the curb).
    for side in (-1, 1):
        width = sec.parking_right if side > 0 else sec.parking_left
        density = rng.uniform(0.1, 0.55) if width > 0 else (0.12 if rng.random() < 0.3 else 0.0)
        s = ego_s + rng.uniform(-2.0, 4.0)
        u = sec.parking_centre(side) if width > 0 else side * (sec.road_edge(side) - 0.6)
        first = True
        while s < ego_s + 110:
            cls = rng.choice(["Car", "Van", "Misc", "Truck"], p=[0.86, 0.09, 0.04, 0.01])
            dims_l = 4.2 if cls == "Car" else 5.5
            # The slot beside the camera is often taken: KITTI's border-truncated cars.
            chance = 0.75 if (first and density > 0) else density
            first = False
            if rng.random() < chance and occ.claim(f"park{side}", s, dims_l / 2, gap=0.3):
                flip = np.pi if (side < 0 and rng.random() < 0.7) else 0.0
                scene.agents.append(_agent(str(cls), rng, road, s, u + rng.normal(0, 0.15),
                                           flip + rng.normal(0, 0.04)))
            s += dims_l + rng.uniform(0.4, 3.0)
    # Moving traffic in every lane: same direction ahead, oncoming in the left lanes.
    lanes = list(range(sec.lanes_right)) + [-(k + 1) for k in range(sec.lanes_left)]
    for lane in lanes:
        near = 7.0 if lane == ego_lane else 2.0
        # Most traffic anywhere ahead, some at 25-50 m where cars are 25-40 px high.
        spots = [rng.uniform(near, s_far) for _ in range(rng.poisson(0.9 if lane >= 0 else 1.1))]
        spots += [rng.uniform(25.0, 50.0) for _ in range(rng.poisson(0.65))]
        if lane < 0 and rng.random() < 0.25:  # oncoming traffic passing beside the camera
            spots.append(rng.uniform(1.0, 8.0))
        for spot in spots:
            s = ego_s + spot
            cls = str(rng.choice(["Car", "Van", "Truck", "Tram"], p=[0.8, 0.1, 0.08, 0.02]))
            half = {"Car": 2.3, "Van": 2.8, "Truck": 6.0, "Tram": 10.0}[cls]
            if occ.claim(f"lane{lane}", s, half, gap=2.0):
                turn = np.pi if lane < 0 else 0.0
                scene.agents.append(_agent(cls, rng, road, s, sec.lane_centre(lane) + rng.normal(
                    0, 0.25), turn + rng.normal(0, 0.03)))
    # Pedestrians on the sidewalks, walking along them or standing.
    for side in (-1, 1):
        walk = sec.sidewalk_right if side > 0 else sec.sidewalk_left
        for _ in range(rng.poisson(0.9)):
            s = ego_s + rng.uniform(2.0, 70.0)
            u = side * (sec.road_edge(side) + rng.uniform(0.5, max(walk - 0.3, 0.6)))
            if occ.claim(f"walk{side}{int(abs(u) * 2)}", s, 0.5, gap=0.2):
                heading = (0.0 if rng.random() < 0.5 else np.pi) + rng.normal(0, 0.2)
                if rng.random() < 0.2:
                    heading = rng.uniform(-np.pi, np.pi)
                scene.agents.append(_agent("Pedestrian", rng, road, s, u, heading))
        if rng.random() < 0.06:  # someone on a bench
            s = ego_s + rng.uniform(6.0, 40.0)
            u = side * (sec.road_edge(side) + max(walk - 0.4, 0.5))
            if occ.claim(f"bench{side}", s, 1.0):
                from roadsight.synth.scenery import bench

                scene.props.append(bench(road, s, u, side))
                scene.agents.append(_agent("Person_sitting", rng, road, s, u - side * 0.1,
                                           side * np.pi / 2 + np.pi))
    # Someone crossing the street.
    if rng.random() < 0.25:
        s = ego_s + rng.uniform(8.0, 45.0)
        u = rng.uniform(-sec.road_edge(-1), sec.road_edge(1))
        scene.agents.append(_agent("Pedestrian", rng, road, s, u, rng.choice([-1, 1]) * np.pi / 2
                                   + rng.normal(0, 0.2)))
    # A dense crowd now and then: becomes one DontCare region, like KITTI's.
    if rng.random() < 0.08:
        side = int(rng.choice([-1, 1]))
        s = ego_s + rng.uniform(12.0, 45.0)
        base = side * (sec.road_edge(side) + 1.0)
        group = 1
        for _ in range(int(rng.integers(5, 10))):
            scene.agents.append(_agent("Pedestrian", rng, road, s + rng.uniform(-2.0, 2.0),
                                       base + side * rng.uniform(-0.3, 1.5),
                                       rng.uniform(-np.pi, np.pi), group=group))
    # Cyclists: at the right edge of the road, on the far side, or on the sidewalk.
    for _ in range(rng.poisson(0.45)):
        s = ego_s + rng.uniform(4.0, 55.0)
        where = rng.random()
        if where < 0.5:
            u, turn, strip = sec.lanes_right * sec.lane_width - 0.7, 0.0, "bike1"
        elif where < 0.8:
            u, turn, strip = -sec.lanes_left * sec.lane_width + 0.7, np.pi, "bike-1"
        else:
            side = int(rng.choice([-1, 1]))
            u, turn, strip = sec.sidewalk_centre(side), float(rng.choice([0, np.pi])), f"bw{side}"
        if occ.claim(strip, s, 1.0):
            scene.agents.append(_agent("Cyclist", rng, road, s, u + rng.normal(0, 0.2),
                                       turn + rng.normal(0, 0.08)))


def street_scene(rng: np.random.Generator, ego_lane: int = 0) -> tuple[Scene, float, float]:
    """A random street with scenery and traffic; returns it with the ego's (s, u)."""
    section = sample_section(rng)
    road = sample_road(rng, section)
    crosswalks = (float(rng.uniform(10, 40)),) if rng.random() < 0.15 else ()
    scene = Scene(road=road, look=sample_look(rng), crosswalks=crosswalks)
    add_scenery(scene, rng, -20.0, 220.0)
    lane = min(ego_lane, section.lanes_right - 1)
    add_traffic(scene, rng, 0.0, lane)
    return scene, 0.0, section.lane_centre(lane) + float(rng.normal(0, 0.3))
