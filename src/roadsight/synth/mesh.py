"""Polygon meshes: the one geometry type the renderer draws.

A mesh is a soup of convex planar faces sharing one vertex array, so that a whole object is
moved with one matrix product and culled/shaded with vectorized numpy — the renderer's Python
loop then only visits faces that face the camera. Faces are wound so that
``(v1 - v0) x (v2 - v0)`` points out of the solid; builders fix the winding from the solid's
centre, so shape code only has to list corners.

Object-local frame (KITTI's): x along the object's length (its heading), y down, z across; the
origin is the centre of the bottom face, so ``R_y(rotation_y) @ p + location`` puts a local
point into camera coordinates exactly as KITTI's 3D box convention does.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# Surface kinds the renderer textures per pixel (everything else is flat-shaded).
FLAT = 0
GLASS = 1  # darker towards the bottom, like a reflecting window
FACADE = 2  # a grid of windows on a building wall
FOLIAGE = 3  # leafy mottling
GLOSS = 4  # car paint: reflects the bright sky above its belt line, the dark street below


@dataclass
class Mesh:
    """Convex faces over a shared vertex array.

    vertices: (M, 3) float64; start/count: (F,) int64 index range of each face's vertices;
    colour: (F, 3) float32 linear RGB in [0, 1]; kind: (F,) int8 surface kind;
    normal: (F, 3) float64 unit outward normals.
    """

    vertices: np.ndarray
    start: np.ndarray
    count: np.ndarray
    colour: np.ndarray
    kind: np.ndarray
    normal: np.ndarray

    @property
    def n_faces(self) -> int:
        return len(self.start)

    @classmethod
    def empty(cls) -> Mesh:
        return cls(np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64),
                   np.zeros((0, 3), np.float32), np.zeros(0, np.int8), np.zeros((0, 3)))

    def transformed(self, rotation: np.ndarray, translation: Sequence[float]) -> Mesh:
        """``rotation @ p + translation`` for every vertex (normals rotate along)."""
        t = np.asarray(translation, dtype=np.float64)
        return Mesh(self.vertices @ rotation.T + t, self.start, self.count, self.colour,
                    self.kind, self.normal @ rotation.T)

    def scaled(self, scale: Sequence[float]) -> Mesh:
        """Stretch along the local axes; normals follow the inverse transpose."""
        s = np.asarray(scale, dtype=np.float64)
        n = self.normal / s
        n = n / (np.linalg.norm(n, axis=1, keepdims=True) + 1e-12)
        return Mesh(self.vertices * s, self.start, self.count, self.colour, self.kind, n)

    def painted(self, palette: np.ndarray) -> Mesh:
        """Replace slot markers (see ``slot``) by ``palette[slot]`` colours.

        Prototype meshes are built once with markers in place of the colours that vary per
        instance (paint, clothes, skin), then painted per road user: geometry is shared, only
        the colour table is new.
        """
        marked = self.colour[:, 0] < 0
        if not marked.any():
            return self
        colour = self.colour.copy()
        colour[marked] = palette[self.colour[marked, 1].astype(np.int64)]
        return Mesh(self.vertices, self.start, self.count, colour, self.kind, self.normal)


def slot(index: int) -> np.ndarray:
    """A marker colour meaning "palette entry ``index``" (negative red cannot be a colour)."""
    return np.array([-1.0, float(index), 0.0], np.float32)


def concat(meshes: Sequence[Mesh]) -> Mesh:
    """One mesh holding all faces of ``meshes``."""
    meshes = [m for m in meshes if m.n_faces]
    if not meshes:
        return Mesh.empty()
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.start + o for m, o in zip(meshes, offsets, strict=True)]),
        np.concatenate([m.count for m in meshes]),
        np.concatenate([m.colour for m in meshes]),
        np.concatenate([m.kind for m in meshes]),
        np.concatenate([m.normal for m in meshes]),
    )


def rotation_y(angle: float) -> np.ndarray:
    """KITTI's R_y: local heading (1, 0, 0) becomes (cos a, 0, -sin a) in camera coordinates."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_z(angle: float) -> np.ndarray:
    """Rotation about the local z axis (across the object): tilts limbs and bicycle frames."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def from_faces(faces: Sequence[np.ndarray], colour: Sequence[float] | np.ndarray,
               kind: int | Sequence[int] = FLAT, centre: Sequence[float] | None = None) -> Mesh:
    """A mesh from a list of (n, 3) corner arrays, wound to face away from ``centre``.

    ``centre`` defaults to the mean of all corners, right for a convex solid; decals pass a
    point behind the surface they sit on.
    """
    faces = [np.asarray(f, dtype=np.float64) for f in faces]
    verts = np.concatenate(faces)
    mid = verts.mean(axis=0) if centre is None else np.asarray(centre, dtype=np.float64)
    count = np.array([len(f) for f in faces], dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    # Vectorized over faces: normal from the first three corners, flipped to face outwards.
    v0, v1, v2 = verts[start], verts[start + 1], verts[start + 2]
    n = np.cross(v1 - v0, v2 - v0)
    centroid = np.add.reduceat(verts, start) / count[:, None]
    flip = np.einsum("ij,ij->i", n, centroid - mid) < 0
    if flip.any():
        for f in np.flatnonzero(flip):
            s, c = start[f], count[f]
            verts[s:s + c] = verts[s:s + c][::-1].copy()
        n[flip] = -n[flip]
    n = n / (np.linalg.norm(n, axis=1, keepdims=True) + 1e-12)
    colours = np.broadcast_to(np.asarray(colour, dtype=np.float32), (len(faces), 3)).copy()
    kinds = np.broadcast_to(np.asarray(kind, dtype=np.int8), (len(faces),)).copy()
    return Mesh(verts, start, count, colours, kinds, n)


def box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float,
        colour: Sequence[float], kind: int = FLAT) -> Mesh:
    """Axis-aligned box in the local frame."""
    c = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
    quads = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    return from_faces([c[q] for q in quads], colour, kind)


def extrude_z(profile: np.ndarray, z0: float, z1: float, colour: Sequence[float],
              side_colour: Sequence[float] | None = None, kind: int = FLAT) -> Mesh:
    """A convex (x, y) outline extruded across z: car bodies and cabins seen from the side.

    The two outline caps get ``side_colour`` (the flanks), the strips around get ``colour``.
    """
    p = np.asarray(profile, dtype=np.float64)
    k = len(p)
    near = np.column_stack([p, np.full(k, z0)])
    far = np.column_stack([p, np.full(k, z1)])
    strips = [np.array([near[i], near[(i + 1) % k], far[(i + 1) % k], far[i]]) for i in range(k)]
    caps = from_faces([near, far], side_colour if side_colour is not None else colour, kind,
                      centre=np.concatenate([near, far]).mean(axis=0))
    body = from_faces(strips, colour, kind, centre=np.concatenate([near, far]).mean(axis=0))
    return concat([caps, body])


def prism_y(outline_xz: np.ndarray, y0: float, y1: float, colour: Sequence[float],
            kind: int = FLAT) -> Mesh:
    """A convex (x, z) footprint extruded vertically from y0 to y1 (poles, trunks, heads)."""
    p = np.asarray(outline_xz, dtype=np.float64)
    k = len(p)
    lo = np.column_stack([p[:, 0], np.full(k, y0), p[:, 1]])
    hi = np.column_stack([p[:, 0], np.full(k, y1), p[:, 1]])
    strips = [np.array([lo[i], lo[(i + 1) % k], hi[(i + 1) % k], hi[i]]) for i in range(k)]
    return from_faces([lo, hi, *strips], colour, kind)


def circle(radius: float, n: int, phase: float = 0.0) -> np.ndarray:
    """(n, 2) corners of a regular n-gon."""
    a = phase + 2 * np.pi * np.arange(n) / n
    return radius * np.column_stack([np.cos(a), np.sin(a)])


def cylinder_y(radius: float, y0: float, y1: float, colour: Sequence[float], n: int = 6,
               x: float = 0.0, z: float = 0.0) -> Mesh:
    """Vertical n-sided cylinder centred at (x, z)."""
    return prism_y(circle(radius, n) + np.array([x, z]), y0, y1, colour)


def disc_z(centre: Sequence[float], radius: float, half_width: float, colour: Sequence[float],
           n: int = 8) -> Mesh:
    """A wheel: an n-gon in the (x, y) plane extruded across z by +-half_width."""
    ring = circle(radius, n, phase=np.pi / n) + np.asarray(centre[:2])
    return extrude_z(ring, centre[2] - half_width, centre[2] + half_width, colour)


def ellipsoid(centre: Sequence[float], radii: Sequence[float], colour: Sequence[float],
              kind: int = FLAT, n_lon: int = 6, n_lat: int = 3) -> Mesh:
    """Low-poly ellipsoid (bands of planar quads, triangle caps): heads and tree crowns."""
    cx, cy, cz = centre
    rx, ry, rz = radii
    lats = np.linspace(-np.pi / 2, np.pi / 2, n_lat + 1)
    lons = 2 * np.pi * np.arange(n_lon) / n_lon
    rings = [np.column_stack([cx + rx * np.cos(la) * np.cos(lons), np.full(n_lon, cy + ry *
                              np.sin(la)), cz + rz * np.cos(la) * np.sin(lons)])
             for la in lats[1:-1]]
    top = np.array([cx, cy - ry, cz])
    bottom = np.array([cx, cy + ry, cz])
    faces = []
    for i in range(n_lon):
        j = (i + 1) % n_lon
        faces.append(np.array([bottom, rings[0][i], rings[0][j]]))
        faces.append(np.array([top, rings[-1][i], rings[-1][j]]))
        for a, b in itertools.pairwise(rings):
            faces.append(np.array([a[i], a[j], b[j], b[i]]))
    return from_faces(faces, colour, kind, centre=centre)


def quad_decal(corners: np.ndarray, outward: Sequence[float], colour: Sequence[float],
               kind: int = FLAT, offset: float = 0.02) -> Mesh:
    """A flat quad lifted ``offset`` metres along ``outward`` off the surface it decorates."""
    o = np.asarray(outward, dtype=np.float64)
    o = o / np.linalg.norm(o)
    c = np.asarray(corners, dtype=np.float64) + offset * o
    return from_faces([c], colour, kind, centre=c.mean(axis=0) - o)


def segment(p0: Sequence[float], p1: Sequence[float], thickness: float,
            colour: Sequence[float]) -> Mesh:
    """A thin square beam from p0 to p1 (bicycle tubes, arms, lamp arms)."""
    a = np.asarray(p0, dtype=np.float64)
    b = np.asarray(p1, dtype=np.float64)
    d = b - a
    d = d / (np.linalg.norm(d) + 1e-12)
    helper = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(d, helper)
    e1 = e1 / np.linalg.norm(e1) * thickness / 2
    e2 = np.cross(d, e1)
    e2 = e2 / np.linalg.norm(e2) * thickness / 2
    ring = [e1 + e2, e1 - e2, -e1 - e2, -e1 + e2]
    lo = [a + r for r in ring]
    hi = [b + r for r in ring]
    faces = [np.array([lo[i], lo[(i + 1) % 4], hi[(i + 1) % 4], hi[i]]) for i in range(4)]
    faces += [np.array(lo), np.array(hi)]
    return from_faces(faces, colour)
