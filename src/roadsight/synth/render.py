"""One frame: road plane and sky, cast shadows, z-buffered meshes, textures, fog, sensor.

The order matters for realism and for labels alike: shadows darken only the ground (anything
standing on it hides its own pixels of ground anyway), textures modulate faces after the depth
test, fog follows the z-buffer depth, and the sensor model (exposure, contrast, white balance,
gamma, lens blur, noise) runs last on the whole image, as a camera would.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from roadsight.synth.camera import Camera
from roadsight.synth.ground import ground_and_sky, noise_tiles
from roadsight.synth.look import Look
from roadsight.synth.mesh import FACADE, FOLIAGE, GLASS, GLOSS
from roadsight.synth.raster import NEAR, Layer, Raster, rasterize
from roadsight.synth.road import CameraPose, Road

SHADOW_DISTANCE = 70.0  # metres: farther shadows are a few pixels and not worth drawing


@dataclass
class Frame:
    """A rendered image and the raster it came from (for labels)."""

    image: np.ndarray | None  # (H, W, 3) uint8 RGB; None when only labels were wanted
    raster: Raster


def _fog(look: Look, depth: np.ndarray) -> np.ndarray:
    """Share of a surface's own colour left after aerial perspective at ``depth`` metres."""
    return np.exp(-np.minimum(depth, 1e4) / look.fog_distance).astype(np.float32)


def _shader(look: Look, sun_cam: np.ndarray):
    def shade(normals: np.ndarray, colours: np.ndarray, depth: np.ndarray) -> np.ndarray:
        lambert = np.clip(normals @ sun_cam, 0.0, None)[:, None]
        # Sky light comes from above: faces looking up (n_y < 0) get more of it.
        sky = (0.75 - 0.25 * normals[:, 1])[:, None]
        lit = colours * (look.ambient * sky + look.sun * lambert)
        fog = _fog(look, depth)[:, None]
        return (look.haze + fog * (lit - look.haze)).astype(np.float32)

    return shade


def _shadow_mask(camera: Camera, sun_cam: np.ndarray, casters: list[np.ndarray]) -> np.ndarray:
    """Pixels of the road plane in the shadow of any caster (point sets in camera coords).

    Each shadow is the convex hull of the caster's points followed along the light down to
    the plane, filled by OpenCV at 1/16 pixel precision (a shadow only darkens the ground, so
    its edge pixels need no exact rule; labels never depend on it).
    """
    import cv2

    mask = np.zeros((camera.height, camera.width), np.uint8)
    if sun_cam[1] > -0.05:  # sun at or below the horizon: no crisp shadows
        return mask.view(bool)
    h = camera.mount_height
    for pts in casters:
        if pts[:, 2].max() < NEAR or pts[:, 2].min() > SHADOW_DISTANCE:
            continue
        # Follow the light from each point down to the plane y = h.
        t = (h - pts[:, 1]) / (-sun_cam[1])
        ground = pts[:, [0, 2]] - t[:, None] * sun_cam[[0, 2]]
        base = pts[pts[:, 1] > h - 0.3][:, [0, 2]]
        hull = cv2.convexHull(np.concatenate([ground, base]).astype(np.float32)).reshape(-1, 2)
        if len(hull) < 3 or hull[:, 1].max() < NEAR:
            continue
        if hull[:, 1].min() < NEAR:
            hull = _clip_ground_polygon(hull.astype(np.float64))
            if len(hull) < 3:
                continue
        uv = np.column_stack([camera.fx * hull[:, 0] / hull[:, 1] + camera.cx,
                              camera.fy * h / hull[:, 1] + camera.cy])
        cv2.fillConvexPoly(mask, np.round(uv * 16).astype(np.int32), 1, cv2.LINE_8, 4)
    return mask.view(bool)


def _clip_ground_polygon(poly: np.ndarray) -> np.ndarray:
    """Clip an (x, z) polygon to z >= NEAR."""
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        if a[1] >= NEAR:
            out.append(a)
        if (a[1] >= NEAR) != (b[1] >= NEAR):
            out.append(a + (NEAR - a[1]) / (b[1] - a[1]) * (b - a))
    return np.array(out)


@functools.cache
def _leaf_pattern(height: int, width: int) -> np.ndarray:
    """A fixed screen-space mottle that makes foliage faces look leafy."""
    fine, _ = noise_tiles()
    ys, xs = np.mgrid[:height, :width]
    leaf = fine[ys & 255, xs & 255] + 0.6 * fine[(ys // 3) & 255, (xs // 3 + 7) & 255]
    return np.clip(0.85 + 0.22 * leaf, 0.4, 1.4).astype(np.float32)


@functools.cache
def _sensor_noise(height: int, width: int) -> np.ndarray:
    """Unit Gaussian noise, twice the image height; each frame reads a random window of it."""
    rng = np.random.default_rng(12345)
    return rng.standard_normal((2 * height, width), dtype=np.float32)


def _textures(camera: Camera, raster: Raster, colour: np.ndarray) -> None:
    """Modulate textured faces in place: window grids on façades, glass, leaves."""
    F = len(raster.face_kind)
    if F == 0:
        return
    shown = raster.face_pixels > 0
    leaf_faces = shown & (raster.face_kind == FOLIAGE)
    if leaf_faces.any():
        # Only the rows that show foliage (crowns and hedges rarely reach the road).
        boxes = raster.face_box[leaf_faces]
        r0, r1 = int(boxes[:, 1].min()), int(boxes[:, 3].max()) + 1
        face = raster.face[r0:r1]
        # Leafy per face, shifted by one so that the background (-1) reads as not leafy.
        leafy = np.concatenate([[False], raster.face_kind == FOLIAGE]).take(face + 1)
        factor = np.where(leafy, _leaf_pattern(camera.height, camera.width)[r0:r1],
                          np.float32(1))
        colour[:, r0:r1] *= factor[None]
    kinds = raster.face_kind
    for f in np.flatnonzero(shown & ((kinds == FACADE) | (kinds == GLASS) | (kinds == GLOSS))):
        x0, y0, x1, y1 = raster.face_box[f]
        region = (slice(y0, y1 + 1), slice(x0, x1 + 1))
        mine = raster.face[region] == f
        y_top, y_bottom = raster.face_yrange[f]
        rows = np.arange(y0, y1 + 1, dtype=np.float32)[:, None]
        Y = (rows - camera.cy) / camera.fy / np.maximum(raster.inv_depth[region], 1e-6)
        if raster.face_kind[f] == GLASS:
            t = np.clip((Y - y_top) / max(y_bottom - y_top, 1e-3), 0, 1)
            colour[(slice(None), *region)] *= np.where(mine, 1.5 - 0.9 * t, 1.0)[None]
            continue
        if raster.face_kind[f] == GLOSS:
            colour[(slice(None), *region)] *= np.where(mine, _gloss(raster, f, Y), 1.0)[None]
            continue
        n, p0 = raster.face_normal[f], raster.face_point[f]
        if abs(n[1]) > 0.1:  # roofs and tops have no windows
            continue
        # A vertical wall: the column alone fixes where along the wall a ray lands.
        xr = (np.arange(x0, x1 + 1, dtype=np.float64) - camera.cx) / camera.fx
        z = (n @ p0) / (n[0] * xr + n[2])
        along = (xr * z - p0[0]) * n[2] - (z - p0[2]) * n[0]
        fs = along / 3.0
        fs -= np.floor(fs)
        up = y_bottom - Y
        ft = up / 3.2
        ft -= np.floor(ft)
        window = mine & ((fs > 0.28) & (fs < 0.72))[None, :] & (ft > 0.3) & (ft < 0.78) & (up > 2.5)
        if not window.any():
            continue
        block = colour[(slice(None), *region)]
        lit = [plane[window] for plane in block]  # only the window pixels change
        bright = (lit[0] + lit[1] + lit[2]) / 3 * 2.2 * (0.6 + 0.4 * ft[window])  # grey level
        for c, tint in enumerate((0.25, 0.3, 0.36)):
            block[c][window] = (tint * bright).astype(np.float32)


def _gloss(raster: Raster, f: int, Y: np.ndarray) -> np.ndarray | np.float32:
    """Gain of glossy paint at camera heights ``Y`` on face ``f``: roofs and bonnets mirror
    the sky; a flank is bright down to its reflected horizon, about 40 % down, darker below
    (the street it mirrors), which is what makes a real car body read as curved metal."""
    if -raster.face_normal[f][1] > 0.6:
        return np.float32(1.25)
    y_top, y_bottom = raster.face_yrange[f]
    t = np.clip((Y - y_top) / max(y_bottom - y_top, 1e-3), 0, 1)
    return (1.3 - 0.6 * np.clip((t - 0.3) / 0.25, 0, 1) - 0.1 * t).astype(np.float32)


def _sensor(image: np.ndarray, look: Look, rng: np.random.Generator) -> np.ndarray:
    """Exposure, white balance, noise, gamma/contrast and lens blur: (3, H, W) -> uint8 HWC.

    Noise is added in linear light before the tone curve, so it shows most in the shadows,
    as on a real sensor. Each step is one OpenCV pass over a plane (no numpy temporaries);
    the blur is the sub-pixel box blur ``[r, 1, r] / (1 + 2r)`` in both directions.
    """
    import cv2

    H, W = image.shape[1:]
    off = int(rng.integers(H))
    noise = _sensor_noise(H, W)[off:off + H]
    noise_scale = look.noise_sigma / 255 * 0.35
    # Tone curve y = a sqrt(x) + b (gamma 1/2 ~ sRGB, then contrast about mid-grey). Clipping
    # x below at the level where y reaches 0 keeps y >= 0, so the saturating conversion to
    # uint8 clips both ends as a lookup table would.
    a = 255 * look.contrast
    b = 127.5 * (1 - look.contrast)
    black = (b / a) ** 2 if b < 0 else 0.0
    planes = []
    for c in range(3):
        lin = cv2.addWeighted(image[c], look.exposure * float(look.white_balance[c]), noise,
                              noise_scale, 0.0)
        cv2.max(lin, black, dst=lin)
        cv2.min(lin, 1.0, dst=lin)
        cv2.sqrt(lin, dst=lin)
        planes.append(cv2.convertScaleAbs(lin, alpha=a, beta=b))
    out = cv2.merge(planes)
    if look.blur > 0:
        k = np.array([look.blur, 1.0, look.blur], np.float32) / np.float32(1 + 2 * look.blur)
        out = cv2.sepFilter2D(out, -1, k, k, borderType=cv2.BORDER_REPLICATE)
    return out


def render_frame(camera: Camera, pose: CameraPose, road: Road, s_cam: float, look: Look,
                 layers: list[Layer], casters: list[np.ndarray], rng: np.random.Generator,
                 crosswalks: tuple[float, ...] = (), image: bool = True) -> Frame:
    """Render the scene seen from ``pose`` (meshes and casters already in camera coords).

    With ``image=False`` only the z-buffer pass runs (what labels need), no shading.
    """
    sun_cam = look.sun_in_camera(pose.yaw)
    if not image:
        return Frame(None, rasterize(camera, layers, _shader(look, sun_cam)))
    background, depth_row = ground_and_sky(camera, pose, road, s_cam, look, crosswalks)
    sun_height = max(0.0, -float(sun_cam[1]))
    lit = look.ambient + look.sun * sun_height
    in_shadow = look.ambient + look.sun * sun_height * (1 - look.shadow_strength)
    shadow = _shadow_mask(camera, sun_cam, casters)
    # Ground depth falls with the row, so the ground is one band of rows: slices, not masks.
    ground = np.flatnonzero(np.isfinite(depth_row))
    g = slice(int(ground[0]), int(ground[-1]) + 1) if len(ground) else slice(0, 0)
    fog_row = _fog(look, depth_row[g])
    shaded = np.flatnonzero(shadow[g])
    # Lit in place: haze + fog (colour light - haze) = colour (fog light) + haze (1 - fog),
    # with the light of a shadowed pixel the lit one times in_shadow / lit.
    for c in range(3):
        plane = background[c, g]
        plane *= (fog_row * np.float32(lit[c]))[:, None]
        if len(shaded):
            flat = plane.reshape(-1)
            flat[shaded] *= np.float32(in_shadow[c] / lit[c])
        plane += (np.float32(look.haze[c]) * (1 - fog_row))[:, None]
    raster = rasterize(camera, layers, _shader(look, sun_cam))
    colour = background
    if len(raster.face_colour):
        # Face colours gathered only where a face was drawn, by flat index (much faster than
        # a boolean mask), one contiguous plane at a time.
        drawn = np.flatnonzero(raster.face >= 0)
        shown = raster.face.reshape(-1)[drawn]
        for c, face_colour in enumerate(np.ascontiguousarray(raster.face_colour.T)):
            colour[c].reshape(-1)[drawn] = face_colour.take(shown)
    _textures(camera, raster, colour)
    return Frame(_sensor(colour, look, rng), raster)
