"""Unlabelled scenery along a road: buildings, trees, street lamps, signs, bins, hedges.

Clutter is what makes detection hard in KITTI: vertical edges of poles and trunks look like
pedestrians from afar, windows and shop fronts look like cars, and all of it occludes and
shades the road users. Props are built in a local frame (x along the road, y down, z to the
left, as shapes are) and placed at road coordinates (s, u) with the road's heading.
"""

from __future__ import annotations

import functools

import numpy as np

from roadsight.synth.mesh import (
    FACADE,
    FOLIAGE,
    Mesh,
    box,
    concat,
    cylinder_y,
    ellipsoid,
    rotation_y,
    slot,
)
from roadsight.synth.road import Road
from roadsight.synth.scene import Prop

FACADE_COLOURS = np.array([[0.8, 0.75, 0.65], [0.9, 0.88, 0.82], [0.6, 0.55, 0.5],
                           [0.55, 0.3, 0.22], [0.85, 0.7, 0.55], [0.7, 0.72, 0.7],
                           [0.75, 0.6, 0.45], [0.45, 0.45, 0.48]], np.float32)
ROOF_COLOURS = np.array([[0.45, 0.18, 0.12], [0.25, 0.25, 0.28], [0.5, 0.3, 0.2]], np.float32)


def _place(mesh: Mesh, local_caster: np.ndarray, road: Road, s: float, u: float,
           reach: float, turn: float = 0.0) -> Prop:
    """Put a locally built prop at road coordinates (s, u), aligned with the road."""
    X, Z, psi = road.pose(s, u)
    # Local x along the road: heading psi is rotation_y(psi - pi/2) in world axes.
    R = rotation_y(psi - np.pi / 2 + turn)
    t = np.array([float(X), 0.0, float(Z)])
    return Prop(mesh.transformed(R, t), local_caster @ R.T + t, float(X), float(Z), reach)


def _box_corners(x0, x1, y0, y1, z0, z1) -> np.ndarray:
    return np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])


@functools.cache
def _unit(shape: str, kind: int = 0) -> Mesh:
    """Unit prototypes (colour slot 0) stretched per instance: cheap to place by the hundred."""
    c = slot(0)
    if shape == "box":  # x, z in [-0.5, 0.5], y in [-1, 0]
        return box(-0.5, 0.5, -1.0, 0.0, -0.5, 0.5, c, kind)
    if shape == "cylinder":  # radius 1, y in [-1, 0]
        return cylinder_y(1.0, -1.0, 0.0, c, n=5)
    if shape == "crown":  # radius 1 around the origin
        return ellipsoid((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), c, kind, n_lon=7, n_lat=4)
    if shape == "roof":  # gable roof over x in [-0.5, 0.5], z in [-0.5, 0.5], ridge at y = -1
        from roadsight.synth.mesh import from_faces

        p = np.array([[-0.5, 0.0], [0.5, 0.0], [0.0, -1.0]])  # (z, y)
        slopes = [np.array([[-0.5, p[a][1], p[a][0]], [0.5, p[a][1], p[a][0]],
                            [0.5, p[b][1], p[b][0]], [-0.5, p[b][1], p[b][0]]])
                  for a, b in ((0, 2), (2, 1))]
        gables = [np.array([[x, q[1], q[0]] for q in p]) for x in (-0.5, 0.5)]
        roof = from_faces(slopes + gables, c, centre=(0, -0.3, 0))
        roof.colour[2:] = slot(1)
        return roof
    raise ValueError(shape)


def _part(shape: str, scale, offset, colour, kind: int = 0, second=None) -> Mesh:
    """A unit prototype stretched by ``scale``, moved by ``offset``, painted (slots 0, 1)."""
    proto = _unit(shape, kind)
    s = np.asarray(scale, dtype=np.float64)
    if shape == "box":  # axis-aligned faces: stretching keeps their normals
        normal = proto.normal
    else:
        normal = proto.normal / s
        normal /= np.sqrt(np.einsum("ij,ij->i", normal, normal))[:, None]
    pal = np.array([colour, colour if second is None else second], np.float32)
    return Mesh(proto.vertices * s + np.asarray(offset, dtype=np.float64), proto.start,
                proto.count, pal.take(_slots(shape, kind), axis=0), proto.kind, normal)


@functools.cache
def _slots(shape: str, kind: int = 0) -> np.ndarray:
    """Which palette entry (0 or 1) each face of a unit prototype takes."""
    return _unit(shape, kind).colour[:, 1].astype(np.int64)


def building(road: Road, s: float, u: float, side: int, length: float,
             rng: np.random.Generator) -> Prop:
    """A block of flats: façade with a window grid facing the road, a pitched or flat roof."""
    height = float(rng.uniform(5.0, 16.0))
    depth = float(rng.uniform(8.0, 12.0))
    colour = np.clip(FACADE_COLOURS[rng.integers(len(FACADE_COLOURS))] * rng.uniform(0.85, 1.1),
                     0, 1)
    # Local z points to the road's left; the façade (z = 0) faces the road.
    zc = -side * depth / 2
    parts = [_part("box", (length, height, depth), (0, 0, zc), colour, FACADE)]
    if rng.random() < 0.6:
        roof = ROOF_COLOURS[rng.integers(len(ROOF_COLOURS))]
        parts.append(_part("roof", (length, rng.uniform(1.5, 4.0), depth), (0, -height, zc), roof,
                           second=colour))
    if rng.random() < 0.5:  # a door on the ground floor
        xd = rng.uniform(-length / 2 + 1, length / 2 - 2)
        parts.append(_part("box", (1.1, 2.2, 0.1), (xd, 0, -side * 0.02), colour * 0.4))
    caster = _box_corners(-length / 2, length / 2, -height, 0.0, min(0, -side * depth),
                          max(0, -side * depth))
    return _place(concat(parts), caster, road, s, u, reach=max(length, depth))


def tree(road: Road, s: float, u: float, rng: np.random.Generator) -> Prop:
    trunk_h = rng.uniform(1.8, 3.5)
    r = rng.uniform(1.2, 2.8)
    green = np.clip(np.array([0.16, 0.3, 0.1]) * rng.uniform(0.7, 1.3, 3), 0, 1)
    tr = rng.uniform(0.1, 0.2)
    parts = [_part("cylinder", (tr, trunk_h + r * 0.5, tr), (0, 0, 0), (0.25, 0.18, 0.12)),
             _part("crown", (r, r * rng.uniform(0.9, 1.4), r), (0, -trunk_h - r, 0), green,
                   FOLIAGE)]
    if rng.random() < 0.5:
        parts.append(_part("crown", (0.7 * r,) * 3, (r * 0.5, -trunk_h - r * 1.5, r * 0.3),
                           green * 1.15, FOLIAGE))
    caster = np.array([[0, -trunk_h - 2 * r, 0], [r, -trunk_h - r, 0], [-r, -trunk_h - r, 0],
                       [0, -trunk_h - r, r], [0, -trunk_h - r, -r], [0, 0, 0]])
    return _place(concat(parts), caster, road, s, u, reach=r)


def street_lamp(road: Road, s: float, u: float, side: int, rng: np.random.Generator) -> Prop:
    h = rng.uniform(5.0, 8.0)
    grey = np.full(3, rng.uniform(0.25, 0.5), np.float32)
    arm = 1.5 * side
    parts = [_part("cylinder", (0.08, h, 0.08), (0, 0, 0), grey),
             _part("box", (0.08, 0.08, abs(arm)), (0, -h, arm / 2), grey),
             _part("box", (0.5, 0.2, 0.8), (0, -h + 0.05, arm), (0.9, 0.9, 0.85))]
    caster = np.array([[0, -h, 0], [0, 0, 0], [0, -h, arm]])
    return _place(concat(parts), caster, road, s, u, reach=2.0)


def sign(road: Road, s: float, u: float, rng: np.random.Generator) -> Prop:
    h = rng.uniform(2.0, 2.8)
    colour = [(0.8, 0.1, 0.1), (0.1, 0.2, 0.7), (0.9, 0.75, 0.1)][int(rng.integers(3))]
    parts = [_part("cylinder", (0.04, h, 0.04), (0, 0, 0), (0.6, 0.6, 0.6)),
             _part("box", (0.05, 0.65, 0.7), (0.07, -h + 0.05, 0), colour)]
    return _place(concat(parts), np.array([[0, -h - 0.6, 0], [0, 0, 0]]), road, s, u, reach=1.0,
                  turn=np.pi / 2)


def hedge(road: Road, s: float, u: float, length: float, rng: np.random.Generator) -> Prop:
    h = rng.uniform(0.8, 1.8)
    green = np.clip(np.array([0.14, 0.28, 0.1]) * rng.uniform(0.7, 1.3, 3), 0, 1)
    return _place(_part("box", (length, h, 0.8), (0, 0, 0), green, FOLIAGE),
                  _box_corners(-length / 2, length / 2, -h, 0, -0.4, 0.4), road, s, u,
                  reach=length / 2)


def wall(road: Road, s: float, u: float, length: float, rng: np.random.Generator) -> Prop:
    h = rng.uniform(0.6, 2.0)
    colour = np.clip(np.array([0.55, 0.52, 0.48]) * rng.uniform(0.6, 1.3, 3), 0, 1)
    return _place(_part("box", (length, h, 0.3), (0, 0, 0), colour),
                  _box_corners(-length / 2, length / 2, -h, 0, -0.15, 0.15), road, s, u,
                  reach=length / 2)


def bin_or_bollard(road: Road, s: float, u: float, rng: np.random.Generator) -> Prop:
    if rng.random() < 0.5:
        colour = [(0.1, 0.3, 0.1), (0.2, 0.2, 0.22), (0.1, 0.2, 0.5), (0.5, 0.35, 0.1)][
            int(rng.integers(4))]
        mesh = _part("box", (0.7, 1.1, 0.7), (0, 0, 0), colour)
        caster = _box_corners(-0.35, 0.35, -1.1, 0, -0.35, 0.35)
    else:
        mesh = _part("cylinder", (0.08, 0.9, 0.08), (0, 0, 0), (0.7, 0.7, 0.72))
        caster = np.array([[0, -0.9, 0], [0, 0, 0]])
    return _place(mesh, caster, road, s, u, reach=0.5)


def bench(road: Road, s: float, u: float, side: int) -> Prop:
    wood, iron = (0.45, 0.3, 0.15), (0.2, 0.2, 0.2)
    mesh = concat([_part("box", (1.8, 0.05, 0.44), (0, -0.42, 0), wood),
                   _part("box", (1.8, 0.43, 0.06), (0, -0.47, side * 0.2), wood),
                   _part("box", (0.08, 0.42, 0.4), (-0.76, 0, 0), iron),
                   _part("box", (0.08, 0.42, 0.4), (0.76, 0, 0), iron)])
    return _place(mesh, _box_corners(-0.9, 0.9, -0.9, 0, -0.22, 0.22), road, s, u, reach=1.0)


def treeline(road: Road, s: float, u: float, length: float, rng: np.random.Generator) -> Prop:
    """A far band of woods or hills that breaks the horizon."""
    h = rng.uniform(8.0, 25.0)
    green = np.clip(np.array([0.12, 0.22, 0.1]) * rng.uniform(0.7, 1.4, 3), 0, 1)
    return _place(_part("box", (length, h, 10.0), (0, 0, 0), green), np.zeros((0, 3)),
                  road, s, u, reach=length / 2)
