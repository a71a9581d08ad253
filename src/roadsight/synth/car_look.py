"""The detailed car (``--car-look detailed``): what a real car shows a camera that a box does not.

Why: on real KITTI frames a detector trained on ``shapes.car`` (flat paint, wheels stuck on the
flanks, ground visible under the sill) found almost no cars. Real cars in KITTI are read from a
few strong cues, each drawn here inside the same 3D label box as the plain car:

- glossy paint (``mesh.GLOSS``): bright where it reflects the sky, darker below the belt line;
- a body profile with a sloped bonnet and boot, black bumpers and sills;
- wheels sunk in dark wheel arches, with lighter rims;
- a very dark underbody and contact shadow between the wheels (the darkest blob in a street);
- glass all round the cabin between A, B and C pillars; head and tail lights, number plates,
  a grille.

The plain car stays the default (``shapes.car``): the detailed one is a choice of the data set,
so the plain world's bytes do not change.
"""

from __future__ import annotations

import numpy as np

from roadsight.synth.mesh import (
    GLASS,
    GLOSS,
    Mesh,
    box,
    concat,
    disc_z,
    extrude_z,
    from_faces,
    quad_decal,
    slot,
)

CAR_LOOKS = ("plain", "detailed")  # --car-look: shapes.car, or detailed_car below

PAINT = 0  # the palette slot of the paint (shapes.PAINT)
GLASS_TINT = np.array([0.07, 0.09, 0.12], np.float32)
TYRE = np.array([0.035, 0.035, 0.035], np.float32)
RIM = np.array([0.42, 0.43, 0.45], np.float32)
PLASTIC = np.array([0.05, 0.05, 0.055], np.float32)
UNDERBODY = np.array([0.012, 0.012, 0.012], np.float32)
PLATE = np.array([0.85, 0.85, 0.8], np.float32)
HEADLIGHT = np.array([0.9, 0.9, 0.85], np.float32)
TAILLIGHT = np.array([0.6, 0.03, 0.02], np.float32)
SILL = 0.30  # m: height of the body's underside


def _is_convex(outline: np.ndarray) -> bool:
    d = np.roll(outline, -1, axis=0) - outline
    cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool((cross >= -1e-9).all() or (cross <= 1e-9).all())


def _quad_x(x: float, y0: float, y1: float, z0: float, z1: float, outward: float, colour,
            offset: float = 0.012) -> Mesh:
    """A decal on a face of constant x (front or rear), from (y0, z0) to (y1, z1)."""
    corners = np.array([[x, y0, z0], [x, y0, z1], [x, y1, z1], [x, y1, z0]])
    return quad_decal(corners, (outward, 0, 0), colour, offset=offset)


def _pair_x(x: float, y0: float, y1: float, inner: float, outer: float, outward: float,
            colour) -> Mesh:
    """Two decals mirrored across the car (lights), ``inner..outer`` metres off the centre."""
    return concat([_quad_x(x, y0, y1, s * inner, s * outer, outward, colour) for s in (-1, 1)])


def _arch(cx: float, r: float, z: float, side: int) -> Mesh:
    """The dark wheel arch on a flank: a half hexagon-ish fan above the axle, down to the sill."""
    a = np.linspace(0, np.pi, 6)
    pts = np.column_stack([cx + 1.18 * r * np.cos(a), -SILL - 1.18 * r * np.sin(a),
                           np.full(6, z)])
    pts[[0, -1], 1] = -SILL
    return quad_decal_poly(pts, (0, 0, side), PLASTIC)


def quad_decal_poly(corners: np.ndarray, outward, colour, offset: float = 0.01) -> Mesh:
    """A flat convex polygon decal (``mesh.quad_decal`` for any number of corners)."""
    o = np.asarray(outward, dtype=np.float64)
    o = o / np.linalg.norm(o)
    c = np.asarray(corners, dtype=np.float64) + offset * o
    return from_faces([c], colour, centre=c.mean(axis=0) - o)


def _wheel(cx: float, r: float, w: float, side: int) -> Mesh:
    """Tyre in its arch, rim on its outer face; all inside |z| <= w / 2."""
    zt = side * (w / 2 - 0.125)
    tyre = disc_z((cx, -r, zt), r, 0.1, TYRE, n=10)
    rim = disc_z((cx, -r, side * (w / 2 - 0.017)), 0.6 * r, 0.008, RIM, n=10)
    hub = disc_z((cx, -r, side * (w / 2 - 0.006)), 0.18 * r, 0.003, PLASTIC, n=6)
    return concat([tyre, rim, hub])


def detailed_car(dims, rng: np.random.Generator, phase: float) -> Mesh:
    """Sedan/hatchback with glossy paint, arches, rims, bumpers, plates and a dark underbody."""
    h, w, ln = dims
    paint = slot(PAINT)
    r = min(0.33, 0.21 * h)
    belt = -(0.6 + 0.05 * rng.random()) * h
    bonnet = -(0.44 + 0.04 * rng.random()) * h
    hatch = rng.random() < 0.4  # a hatchback has a short steep tail, a sedan a boot
    xf = ln / 2 - (0.27 + 0.05 * rng.random()) * ln  # windscreen base
    xr = -ln / 2 + ((0.04 + 0.05 * rng.random()) if hatch else (0.17 + 0.06 * rng.random())) * ln
    front, rear = ln / 2 - 0.03, -ln / 2 + 0.03
    # Side outline of the lower body, (x, y) with y up negative, convex.
    low = np.array([[rear + 0.1, -SILL], [front - 0.12, -SILL], [front, -SILL - 0.1],
                    [front, bonnet + 0.1], [front - 0.15, bonnet], [xf, belt + 0.04],
                    [xr, belt], [rear, belt + 0.12], [rear, -SILL - 0.1]])
    if not _is_convex(low):
        raise AssertionError("detailed car profile is not convex")
    zb = w / 2 - 0.05  # flank plane: the wheels stand just outside it
    body = extrude_z(low, -zb, zb, paint, kind=GLOSS)
    # Cabin: glass flanks (side windows), windscreen, painted roof, rear window.
    top = -h
    cabin = np.array([[xr + (0.0 if hatch else 0.02 * ln), belt], [xf, belt + 0.04],
                      [xf - 0.22 * ln, top], [xr + (0.06 if hatch else 0.12) * ln, top]])
    cw = zb - 0.1
    mid = (0, (belt + top) / 2, 0)
    parts = [body, from_faces([np.column_stack([cabin, np.full(4, z)]) for z in (-cw, cw)],
                              GLASS_TINT, GLASS, centre=mid)]
    for i, (col, kind) in enumerate([(paint, GLOSS), (GLASS_TINT, GLASS), (paint, GLOSS),
                                     (GLASS_TINT, GLASS)]):
        a, b = cabin[i], cabin[(i + 1) % 4]
        quad = np.array([[a[0], a[1], -cw], [b[0], b[1], -cw], [b[0], b[1], cw], [a[0], a[1], cw]])
        parts.append(from_faces([quad], col, kind, centre=mid))
    # Pillars on the window flanks: C (rear edge), B (middle), A (front edge), in paint.
    for side in (-1, 1):
        for frac, width in ((0.0, 0.1), (0.47, 0.12), (0.97, 0.14)):
            xb = cabin[0, 0] + frac * (cabin[1, 0] - cabin[0, 0])
            xt = cabin[3, 0] + frac * (cabin[2, 0] - cabin[3, 0])
            c = np.array([[xb, belt + 0.01, side * cw], [xb + width, belt + 0.01, side * cw],
                          [xt + width, top + 0.02, side * cw], [xt, top + 0.02, side * cw]])
            c[:, 0] = np.clip(c[:, 0], min(cabin[:, 0]), max(cabin[:, 0]))
            parts.append(quad_decal(c, (0, 0, side), paint, offset=0.008))
    axles = [ln / 2 - 0.22 * ln, -ln / 2 + 0.2 * ln]
    for side in (-1, 1):
        # Black sill strip and the arches on each flank, then the wheels in front of them.
        sill = np.array([[rear + 0.1, -SILL, side * zb], [front - 0.12, -SILL, side * zb],
                         [front - 0.12, -SILL - 0.07, side * zb],
                         [rear + 0.1, -SILL - 0.07, side * zb]])
        parts.append(quad_decal(sill, (0, 0, side), PLASTIC, offset=0.005))
        for cx in axles:
            parts += [_arch(cx, r, side * (zb + 0.008), side), _wheel(cx, r, w, side)]
    # Front: bumper, grille, headlights, plate. Rear: bumper, tail lights, plate.
    bumper_top = -SILL - 0.2
    parts += [_quad_x(front, -SILL - 0.1, bumper_top, -zb + 0.05, zb - 0.05, 1.0, PLASTIC,
                      offset=0.006),
              _quad_x(front, bumper_top - 0.02, bonnet + 0.12, -0.28, 0.28, 1.0, PLASTIC),
              _pair_x(front, bumper_top - 0.02, bonnet + 0.11, 0.35, zb - 0.08, 1.0, HEADLIGHT),
              _quad_x(front, -SILL - 0.12, -SILL - 0.23, -0.26, 0.26, 1.0, PLATE, offset=0.014),
              _quad_x(rear, -SILL - 0.1, bumper_top, -zb + 0.05, zb - 0.05, -1.0, PLASTIC,
                      offset=0.006),
              _pair_x(rear, belt + 0.26, belt + 0.12, 0.3, zb - 0.06, -1.0, TAILLIGHT),
              _quad_x(rear, bumper_top - 0.04, bumper_top - 0.15, -0.26, 0.26, -1.0, PLATE)]
    # Underbody between the wheels, and the contact shadow on the ground under it; the shadow
    # stays between the axles so the 2D box still ends at the tyres, as KITTI's do.
    parts.append(box(rear + 0.35, front - 0.35, -SILL, -0.14, -zb + 0.2, zb - 0.2, UNDERBODY))
    x0, x1 = axles[1] - 0.4 * r, axles[0] + 0.4 * r
    shadow = np.array([[x0, -0.004, -w / 2 + 0.03], [x1, -0.004, -w / 2 + 0.03],
                       [x1, -0.004, w / 2 - 0.03], [x0, -0.004, w / 2 - 0.03]])
    parts.append(from_faces([shadow], UNDERBODY, centre=(0, 1.0, 0)))
    return concat(parts)
