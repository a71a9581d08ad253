"""Low-poly road users, one builder per KITTI class, each inside its own 3D label box.

Every builder takes the label dimensions (h, w, ln) and a random generator and returns a mesh
in the object-local frame of ``mesh.py`` (x forward, y down, z across, origin at the bottom
centre), never leaving the box ``[-ln/2, ln/2] x [-h, 0] x [-w/2, w/2]`` — so the KITTI 3D box
written in the label really encloses what was drawn. The shapes aim at the cues a detector
uses: a car has a body, a glass cabin, dark wheels and lights; a pedestrian has legs, torso,
arms and a head; a cyclist is a rider on a two-wheeled frame.
"""

from __future__ import annotations

import functools

import numpy as np

from roadsight.synth.car_look import detailed_car
from roadsight.synth.mesh import (
    GLASS,
    Mesh,
    box,
    concat,
    disc_z,
    ellipsoid,
    extrude_z,
    from_faces,
    quad_decal,
    rotation_z,
    segment,
    slot,
)

# Palette slots of a road user: what varies per instance on a shared prototype mesh.
PAINT, SHIRT, TROUSERS, SKIN, HAIR, HELMET = range(6)
N_VARIANTS = 10  # prototype shapes per class
N_PHASES = 8  # animation phases of walkers and cyclists (gait, pedals)

# Typical KITTI dimensions (h, w, ln) in metres and their spread (training-set statistics).
DIMENSIONS = {
    "Car": ((1.53, 1.63, 3.88), (0.13, 0.1, 0.42)),
    "Van": ((2.21, 1.90, 5.08), (0.3, 0.15, 0.6)),
    "Truck": ((3.25, 2.59, 10.1), (0.35, 0.15, 2.5)),
    "Pedestrian": ((1.76, 0.66, 0.84), (0.11, 0.08, 0.15)),
    "Person_sitting": ((1.27, 0.59, 0.80), (0.1, 0.06, 0.12)),
    "Cyclist": ((1.74, 0.60, 1.76), (0.09, 0.08, 0.15)),
    "Tram": ((3.53, 2.54, 16.1), (0.15, 0.08, 4.0)),
    "Misc": ((1.91, 1.51, 3.58), (0.5, 0.35, 1.2)),
}

CAR_PAINT = np.array([[0.8, 0.8, 0.8], [0.05, 0.05, 0.06], [0.45, 0.46, 0.48], [0.25, 0.26, 0.3],
                      [0.55, 0.06, 0.05], [0.06, 0.12, 0.35], [0.15, 0.25, 0.15],
                      [0.6, 0.5, 0.35], [0.7, 0.55, 0.1], [0.3, 0.05, 0.1]], np.float32)
CAR_PAINT_P = np.array([0.22, 0.17, 0.17, 0.12, 0.08, 0.08, 0.04, 0.05, 0.04, 0.03])
CLOTHES = np.array([[0.08, 0.08, 0.1], [0.12, 0.15, 0.3], [0.4, 0.38, 0.3], [0.6, 0.1, 0.1],
                    [0.75, 0.75, 0.72], [0.2, 0.35, 0.2], [0.35, 0.25, 0.15], [0.5, 0.45, 0.6],
                    [0.85, 0.6, 0.15], [0.25, 0.25, 0.28]], np.float32)
SKIN_TONES = np.array([[0.85, 0.65, 0.5], [0.6, 0.42, 0.3], [0.35, 0.22, 0.15]], np.float32)
GLASS_TINT = np.array([0.1, 0.13, 0.17], np.float32)
TYRE = np.array([0.05, 0.05, 0.05], np.float32)


def sample_dimensions(cls: str, rng: np.random.Generator) -> tuple[float, float, float]:
    """(h, w, ln) for a class, clipped to plausible bounds around KITTI's means."""
    mean, spread = DIMENSIONS[cls]
    d = np.asarray(mean) + np.asarray(spread) * np.clip(rng.standard_normal(3), -2, 2)
    return tuple(float(v) for v in np.maximum(d, 0.3 * np.asarray(mean)))


def _wheels(ln: float, w: float, r: float, axles: list[float]) -> Mesh:
    hw = 0.11
    return concat([disc_z((x, -r, side * (w / 2 - hw)), r, hw, TYRE)
                   for x in axles for side in (-1, 1)])


def _lights(x: float, y0: float, y1: float, w: float, colour, outward: float) -> Mesh:
    parts = []
    for side in (-1, 1):
        z0, z1 = sorted((side * (w / 2 - 0.1), side * (w / 2 - 0.35)))
        corners = np.array([[x, y0, z0], [x, y0, z1], [x, y1, z1], [x, y1, z0]])
        parts.append(quad_decal(corners, (outward, 0, 0), colour, offset=0.015))
    return concat(parts)


def car(dims, rng: np.random.Generator, phase: float) -> Mesh:
    """Sedan/hatchback: lower body, glass cabin with a painted roof, four wheels, lights."""
    h, w, ln = dims
    paint = slot(PAINT)
    r = min(0.33, 0.21 * h)
    belt = -0.62 * h
    low = np.array([[-ln / 2, -0.28], [ln / 2, -0.28], [ln / 2, -0.45 * h],
                    [ln / 2 - 0.3, belt + 0.05],
                    [-ln / 2 + 0.2, belt], [-ln / 2, belt + 0.12]])
    body = extrude_z(low, -w / 2 + 0.02, w / 2 - 0.02, paint)
    xf = ln / 2 - 0.3 * ln
    xr = -ln / 2 + (0.12 + 0.1 * rng.random()) * ln
    cabin = np.array([[xr, belt], [xf, belt + 0.05], [xf - 0.22 * ln, -h], [xr + 0.1 * ln, -h]])
    cw = w / 2 - 0.14
    caps = from_faces([np.column_stack([cabin, np.full(4, z)]) for z in (-cw, cw)], GLASS_TINT,
                      GLASS, centre=(0, (belt - h) / 2, 0))
    strips = []
    for i, col in enumerate([paint, GLASS_TINT, paint, GLASS_TINT]):
        a, b = cabin[i], cabin[(i + 1) % 4]
        quad = np.array([[a[0], a[1], -cw], [b[0], b[1], -cw], [b[0], b[1], cw], [a[0], a[1], cw]])
        strips.append(from_faces([quad], col, GLASS if col is GLASS_TINT else 0,
                                 centre=(0, (belt - h) / 2, 0)))
    pillars = []
    for side in (-1, 1):
        xp = xr + 0.45 * (xf - xr)
        c = np.array([[xp, belt + 0.02, side * cw], [xp + 0.12, belt + 0.02, side * cw],
                      [xp + 0.1, -h + 0.03, side * cw], [xp - 0.02, -h + 0.03, side * cw]])
        pillars.append(quad_decal(c, (0, 0, side), paint, offset=0.01))
    front = _lights(ln / 2, -0.45 * h + 0.02, -0.45 * h + 0.14, w, (0.95, 0.92, 0.8), 1.0)
    rear = _lights(-ln / 2, belt + 0.14, belt + 0.28, w, (0.7, 0.04, 0.03), -1.0)
    return concat([body, caps, *strips, *pillars,
                   _wheels(ln, w, r, [ln / 2 - 0.22 * ln, -ln / 2 + 0.2 * ln]), front, rear])


def van(dims, rng: np.random.Generator, phase: float) -> Mesh:
    """Box van: tall one-volume body with a short sloped nose, windscreen and side windows."""
    h, w, ln = dims
    paint = slot(PAINT)
    r = 0.34
    nose = ln / 2 - 0.55
    profile = np.array([[-ln / 2, -0.35], [ln / 2, -0.35], [ln / 2, -0.95], [nose, -1.15],
                        [nose - 0.5, -h], [-ln / 2, -h]])
    body = extrude_z(profile, -w / 2 + 0.02, w / 2 - 0.02, paint)
    screen = np.array([[nose, -1.17, -w / 2 + 0.12], [nose, -1.17, w / 2 - 0.12],
                       [nose - 0.48, -h + 0.08, w / 2 - 0.12], [nose - 0.48, -h + 0.08,
                                                                 -w / 2 + 0.12]])
    # Normal of the sloped windscreen: forward and up, perpendicular to its slope.
    outward = np.array([h - 1.15, -0.5, 0.0])
    parts = [body, quad_decal(screen, outward, GLASS_TINT, GLASS, offset=0.02)]
    n_windows = int(rng.integers(0, 4))
    for side in (-1, 1):
        z = side * (w / 2 - 0.02)
        x0 = nose - 0.55
        segs = [(x0 - 0.8, x0)] + [(x0 - 0.9 - 1.1 * (k + 1), x0 - 0.9 - 1.1 * k - 0.15)
                                   for k in range(n_windows)]
        for a, b in segs:
            if a < -ln / 2 + 0.2:
                continue
            c = np.array([[a, -h + 0.75, z], [b, -h + 0.75, z], [b, -h + 0.2, z], [a, -h + 0.2, z]])
            parts.append(quad_decal(c, (0, 0, side), GLASS_TINT, GLASS))
    rear = np.array([[-ln / 2, -h + 0.2, -w / 2 + 0.25], [-ln / 2, -h + 0.2, w / 2 - 0.25],
                     [-ln / 2, -h + 0.8, w / 2 - 0.25], [-ln / 2, -h + 0.8, -w / 2 + 0.25]])
    parts.append(quad_decal(rear, (-1, 0, 0), GLASS_TINT, GLASS))
    parts += [_wheels(ln, w, r, [ln / 2 - 0.8, -ln / 2 + 0.8]),
              _lights(ln / 2, -0.85, -0.72, w, (0.95, 0.92, 0.8), 1.0),
              _lights(-ln / 2, -1.1, -0.85, w, (0.7, 0.04, 0.03), -1.0)]
    return concat(parts)


def truck(dims, rng: np.random.Generator, phase: float) -> Mesh:
    """Cab-over truck: cab with windscreen in front, tall cargo box behind, three axles."""
    h, w, ln = dims
    cab_l = 2.2
    cab_h = min(h, 3.0) * 0.92
    cab_col = slot(PAINT)
    cargo_col = slot(SHIRT)
    r = 0.5
    parts = [box(ln / 2 - cab_l, ln / 2, -cab_h, -0.6, -w / 2 + 0.05, w / 2 - 0.05, cab_col),
             box(-ln / 2, ln / 2 - cab_l - 0.15, -h, -1.1, -w / 2, w / 2, cargo_col),
             box(-ln / 2 + 0.3, ln / 2 - 0.2, -1.1, -0.55, -w / 2 + 0.35, w / 2 - 0.35,
                 (0.1, 0.1, 0.1))]
    screen = np.array([[ln / 2, -cab_h + 0.15, -w / 2 + 0.2], [ln / 2, -cab_h + 0.15, w / 2 - 0.2],
                       [ln / 2, -cab_h + 1.05, w / 2 - 0.2], [ln / 2, -cab_h + 1.05, -w / 2 + 0.2]])
    parts.append(quad_decal(screen, (1, 0, 0), GLASS_TINT, GLASS))
    for side in (-1, 1):
        z = side * (w / 2 - 0.05)
        c = np.array([[ln / 2 - 0.3, -cab_h + 0.2, z], [ln / 2 - 1.0, -cab_h + 0.2, z],
                      [ln / 2 - 1.0, -cab_h + 0.9, z], [ln / 2 - 0.3, -cab_h + 0.9, z]])
        parts.append(quad_decal(c, (0, 0, side), GLASS_TINT, GLASS))
    parts += [_wheels(ln, w, r, [ln / 2 - 1.2, -ln / 2 + 2.2, -ln / 2 + 1.0]),
              _lights(ln / 2, -1.0, -0.8, w, (0.95, 0.92, 0.8), 1.0),
              _lights(-ln / 2, -1.4, -1.15, w, (0.7, 0.04, 0.03), -1.0)]
    return concat(parts)


def tram(dims, rng: np.random.Generator, phase: float) -> Mesh:
    """Low-floor tram: long box with a window band, darker skirt and a pantograph."""
    h, w, ln = dims
    colour = slot(PAINT)
    body_top = -h + 0.6
    parts = [box(-ln / 2, ln / 2, body_top, -0.35, -w / 2, w / 2, colour),
             box(-ln / 2 + 0.2, ln / 2 - 0.2, -0.35, 0.0, -w / 2 + 0.15, w / 2 - 0.15,
                 (0.12, 0.12, 0.12)),
             segment((-1.0, body_top, 0.0), (0.2, -h, 0.0), 0.06, (0.2, 0.2, 0.2)),
             segment((0.2, -h, 0.0), (1.0, body_top, 0.0), 0.06, (0.2, 0.2, 0.2))]
    for side in (-1, 1):
        z = side * w / 2
        c = np.array([[-ln / 2 + 0.5, body_top + 0.5, z], [ln / 2 - 0.5, body_top + 0.5, z],
                      [ln / 2 - 0.5, body_top + 1.5, z], [-ln / 2 + 0.5, body_top + 1.5, z]])
        parts.append(quad_decal(c, (0, 0, side), GLASS_TINT, GLASS))
    for end in (-1, 1):
        x = end * ln / 2
        c = np.array([[x, body_top + 0.3, -w / 2 + 0.2], [x, body_top + 0.3, w / 2 - 0.2],
                      [x, body_top + 1.5, w / 2 - 0.2], [x, body_top + 1.5, -w / 2 + 0.2]])
        parts.append(quad_decal(c, (end, 0, 0), GLASS_TINT, GLASS))
    return concat(parts)


def misc(dims, rng: np.random.Generator, phase: float) -> Mesh:
    """KITTI's Misc: here a box trailer on one axle with a tow bar."""
    h, w, ln = dims
    colour = slot(PAINT)
    r = min(0.3, 0.25 * h)
    bar = 0.6 if ln > 1.5 else 0.0
    return concat([box(-ln / 2, ln / 2 - bar, -h, -r - 0.1, -w / 2 + 0.12, w / 2 - 0.12, colour),
                   box(ln / 2 - bar - 0.05, ln / 2, -0.45, -0.35, -0.05, 0.05, (0.1, 0.1, 0.1)),
                   _wheels(ln, w, r, [-(bar / 2)])])


def _person(h: float, rng: np.random.Generator, stride: float, sitting: bool = False) -> Mesh:
    """A person of height h: legs (swung by ``stride`` rad), torso, arms, head with hair."""
    shirt, trousers, skin, hair = slot(SHIRT), slot(TROUSERS), slot(SKIN), slot(HAIR)
    parts = []
    if sitting:
        # Seated: thighs forward, shins down; the torso starts at seat height.
        seat = 0.35 * h
        for side in (-1, 1):
            z0, z1 = sorted((side * 0.04, side * 0.2))
            parts.append(box(-0.1, 0.35, -seat - 0.15, -seat, z0, z1, trousers))
            parts.append(box(0.22, 0.35, -seat, 0.0, z0, z1, trousers))
        hip = -seat - 0.15
        torso_h = h - seat - 0.15 - 0.3
    else:
        hip = -0.52 * h
        for side, phase in ((-1, stride), (1, -stride)):
            z0, z1 = sorted((side * 0.03, side * 0.18))
            leg = box(-0.08, 0.08, 0.0, 0.52 * h, z0, z1, trousers)
            parts.append(leg.transformed(rotation_z(phase), (0, hip, 0)))
        torso_h = 0.3 * h
    shoulder = hip - torso_h
    parts.append(box(-0.11, 0.11, shoulder, hip, -0.19, 0.19, shirt))
    for side, phase in ((-1, -0.8 * stride), (1, 0.8 * stride)):
        z0, z1 = sorted((side * 0.19, side * 0.28))
        arm = box(-0.05, 0.05, 0.0, 0.45 if sitting else 0.36 * h, z0, z1, shirt)
        parts.append(arm.transformed(rotation_z(phase + (0.5 if sitting else 0)),
                                     (0, shoulder + 0.03, 0)))
    head_r = 0.11
    neck = shoulder - 0.03
    parts.append(ellipsoid((0.0, neck - head_r * 1.1, 0.0), (head_r, head_r * 1.15, head_r * 0.95),
                           skin))
    parts.append(ellipsoid((-0.02, neck - head_r * 1.45, 0.0), (head_r * 1.05, head_r * 0.8,
                                                                 head_r), hair, n_lat=2))
    return concat(parts)


def pedestrian(dims, rng: np.random.Generator, phase: float) -> Mesh:
    return _person(dims[0], rng, 0.42 * np.sin(2 * np.pi * phase))


def person_sitting(dims, rng: np.random.Generator, phase: float) -> Mesh:
    return _person(dims[0], rng, 0.0, sitting=True)


def _ring(cx: float, cy: float, r: float, colour, n: int = 10) -> Mesh:
    """A bicycle tyre: a flat ring of n trapezoids, wound both ways (seen from either side)."""
    a = 2 * np.pi * np.arange(n + 1) / n
    outer = np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a), np.zeros(n + 1)])
    inner = np.column_stack([cx + (r - 0.06) * np.cos(a), cy + (r - 0.06) * np.sin(a),
                             np.zeros(n + 1)])
    quads = [np.array([outer[i], outer[i + 1], inner[i + 1], inner[i]]) for i in range(n)]
    return concat([from_faces(quads, colour, centre=(cx, cy, side)) for side in (-1.0, 1.0)])


def cyclist(dims, rng: np.random.Generator, phase: float) -> Mesh:
    """A rider on a bicycle: two wheels, frame, bars, and a person leaning forward."""
    h, _, ln = dims
    frame = slot(PAINT)
    wr = min(0.34, ln / 4.4)
    xf, xb = ln / 2 - wr - 0.02, -ln / 2 + wr + 0.02
    seat = (xb + 0.25, -0.95 * h / 1.74)
    bars = (xf - 0.1, -1.05 * h / 1.74)
    crank = ((xf + xb) / 2 - 0.05, -wr)
    parts = [_ring(xf, -wr, wr, TYRE), _ring(xb, -wr, wr, TYRE)]
    tubes = [((xb, -wr), seat), (seat, crank), (crank, (xb, -wr)), (crank, (xf - 0.15, bars[1])),
             (seat, (xf - 0.15, bars[1] + 0.05)), ((xf, -wr), bars)]
    for a, b in tubes:
        parts.append(segment((a[0], a[1], 0), (b[0], b[1], 0), 0.045, frame))
    parts.append(segment((bars[0], bars[1], -0.25), (bars[0], bars[1], 0.25), 0.04,
                         (0.1, 0.1, 0.1)))
    shirt, trousers, skin = slot(SHIRT), slot(TROUSERS), slot(SKIN)
    hip = np.array([seat[0], seat[1] - 0.05])
    shoulder = np.array([hip[0] + 0.32, -h + 0.32])
    crank_angle = 2 * np.pi * phase
    for side, ph in ((-1, crank_angle), (1, crank_angle + np.pi)):
        z = side * 0.12
        foot = np.array([crank[0] + 0.17 * np.cos(ph), crank[1] + 0.17 * np.sin(ph)])
        knee = (hip + foot) / 2 + np.array([0.2, -0.12])
        parts.append(segment((hip[0], hip[1], z), (knee[0], knee[1], z), 0.13, trousers))
        parts.append(segment((knee[0], knee[1], z), (foot[0], foot[1], z), 0.11, trousers))
        parts.append(segment((shoulder[0], shoulder[1], side * 0.18),
                             (bars[0], bars[1], side * 0.22), 0.08, shirt))
    parts.append(segment((hip[0], hip[1], 0), (shoulder[0], shoulder[1], 0), 0.34, shirt))
    head = (shoulder[0] + 0.08, -h + 0.13, 0.0)
    parts.append(ellipsoid(head, (0.11, 0.12, 0.1), skin))
    helmet = slot(HELMET)
    parts.append(ellipsoid((head[0] - 0.01, head[1] - 0.04, 0.0), (0.13, 0.09, 0.12), helmet,
                           n_lat=2))
    return concat(parts)


BUILDERS = {"Car": car, "Van": van, "Truck": truck, "Pedestrian": pedestrian,
            "Person_sitting": person_sitting, "Cyclist": cyclist, "Tram": tram, "Misc": misc}
ANIMATED = ("Pedestrian", "Cyclist")
DETAILED = {"Car": detailed_car}  # classes with a detailed look (synth.car_look)


@functools.cache
def prototype(cls: str, variant: int, phase_bin: int, detailed: bool = False) -> Mesh:
    """A class's mesh at its mean dimensions, built once per (variant, animation phase, look)."""
    rng = np.random.default_rng([variant, list(BUILDERS).index(cls)])
    builder = DETAILED[cls] if detailed else BUILDERS[cls]
    return builder(DIMENSIONS[cls][0], rng, phase_bin / N_PHASES)


def build_all_prototypes() -> int:
    """Build every prototype now (a long run builds them anyway); returns how many."""
    count = 0
    for cls in BUILDERS:
        for variant in range(N_VARIANTS):
            for pbin in range(N_PHASES if cls in ANIMATED else 1):
                prototype(cls, variant, pbin)
                count += 1
    return count


def sample_palette(cls: str, rng: np.random.Generator) -> np.ndarray:
    """(6, 3) colours for the slots PAINT, SHIRT, TROUSERS, SKIN, HAIR, HELMET."""
    pal = np.empty((6, 3), np.float32)
    pal[PAINT] = CAR_PAINT[rng.choice(len(CAR_PAINT), p=CAR_PAINT_P)] * rng.uniform(0.85, 1.15)
    if cls == "Tram":
        pal[PAINT] = [[0.85, 0.1, 0.1], [0.9, 0.9, 0.88], [0.9, 0.75, 0.1]][int(rng.integers(3))]
    elif cls == "Misc":
        pal[PAINT] = 0.5 * rng.uniform(0.5, 1.6, 3)
    pal[SHIRT] = CLOTHES[rng.integers(len(CLOTHES))]
    if cls == "Truck":
        pal[SHIRT] = (0.8 * rng.uniform(0.7, 1.1) if rng.random() < 0.6
                      else CAR_PAINT[rng.integers(len(CAR_PAINT))])
    pal[TROUSERS] = CLOTHES[rng.integers(len(CLOTHES))] * 0.8
    pal[SKIN] = SKIN_TONES[rng.integers(len(SKIN_TONES))]
    pal[HAIR] = np.array([0.08, 0.06, 0.04]) * rng.uniform(0.5, 3.0)
    pal[HELMET] = CLOTHES[rng.integers(len(CLOTHES))]
    return np.clip(pal, 0.0, 1.0)


def build(cls: str, dims, variant: int, palette: np.ndarray, phase: float = 0.0,
          detailed: bool = False) -> Mesh:
    """The mesh of a road user: a shared prototype stretched to ``dims`` (h, w, ln), painted.

    ``phase`` in [0, 1) animates walkers' gait and cyclists' pedals; other classes ignore it.
    ``detailed``: the class's detailed look where it has one (``DETAILED``), else the plain one.
    """
    h0, w0, l0 = DIMENSIONS[cls][0]
    h, w, ln = dims
    pbin = int(phase * N_PHASES) % N_PHASES if cls in ANIMATED else 0
    mesh = prototype(cls, variant % N_VARIANTS, pbin, detailed and cls in DETAILED)
    return mesh.scaled((ln / l0, h / h0, w / w0)).painted(palette)
