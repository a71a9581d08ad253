"""The road plane and the sky, shaded per pixel.

With a level camera each image row below the horizon sees the ground at one depth
``z = fy * h / (v - cy)``, so the road's centreline only has to be located once per row; the
lateral offset and arc length of every pixel then follow from its column. Markings are box
filtered by the pixel's footprint, so distant lane lines fade instead of flickering.
"""

from __future__ import annotations

import functools

import numpy as np

from roadsight.synth.camera import Camera
from roadsight.synth.look import Look
from roadsight.synth.road import STEP, CameraPose, Road

MAX_GROUND_DEPTH = 600.0
TILE = 256


@functools.cache
def noise_tiles() -> tuple[np.ndarray, np.ndarray]:
    """Two fixed 256x256 noise tiles (fine grain, soft blotches), zero mean, unit-ish range.

    Fixed content (seed 0) keeps the world deterministic without spending per-scene time.
    """
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(0)
    fine = rng.standard_normal((TILE, TILE)).astype(np.float32)
    soft = gaussian_filter(rng.standard_normal((TILE, TILE)), 6, mode="wrap")
    soft = (soft / soft.std()).astype(np.float32)
    return fine, soft


def _line(lat: np.ndarray, centre: float, width: float, foot: np.ndarray) -> np.ndarray:
    """Coverage of a painted line of ``width`` at lateral ``centre``, box-filtered by ``foot``."""
    return np.clip((0.5 * (width + foot) - np.abs(lat - centre)) / foot, 0.0, 1.0)


def _dashes(along: np.ndarray, period: float, dash: float, foot_s: np.ndarray) -> np.ndarray:
    """1 on a dash, 0 in a gap; the mean duty cycle where rows span more than a period."""
    on = ((along - np.floor(along * (1 / period)) * period) < dash).astype(np.float32)
    return np.where(foot_s > 0.35 * period, dash / period, on)


def centreline_rows(camera: Camera, pose: CameraPose, road: Road, s_cam: float,
                    depth: np.ndarray):
    """Per image row: the centreline's camera x, its heading relative to the camera, its s.

    Only the stretch of road ahead whose depth keeps growing is used (a road turning more than
    90 degrees inside the view would fold onto itself); rows beyond it have ``valid`` False.
    """
    sel = (road.s >= s_cam - 10.0) & (road.s <= s_cam + MAX_GROUND_DEPTH)
    xc, zc = pose.to_camera(road.X[sel], road.Z[sel])
    psi = road.psi[sel] - pose.yaw
    s = road.s[sel]
    grow = np.diff(zc) > 0.2 * STEP
    stop = np.flatnonzero(~grow)
    ahead = np.flatnonzero(zc > 0)
    first_ahead = ahead[0] if len(ahead) else len(zc)
    stop = stop[stop >= first_ahead]
    end = int(stop[0]) + 1 if len(stop) else len(zc)
    begin = 0
    back = np.flatnonzero(~grow[:first_ahead]) if first_ahead > 0 else np.zeros(0, int)
    if len(back):
        begin = int(back[-1]) + 1
    xc, zc, psi, s = xc[begin:end], zc[begin:end], psi[begin:end], s[begin:end]
    if len(zc) < 2:
        return (np.zeros_like(depth), np.zeros_like(depth), np.zeros_like(depth),
                np.zeros(depth.shape, bool))
    valid = (depth >= zc[0]) & (depth <= zc[-1])
    return (np.interp(depth, zc, xc), np.interp(depth, zc, psi), np.interp(depth, zc, s), valid)


def ground_and_sky(camera: Camera, pose: CameraPose, road: Road, s_cam: float, look: Look,
                   crosswalks: tuple[float, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """(3, H, W) colours of the road plane and sky, and (H,) ground depth per row (inf: sky)."""
    H, W = camera.height, camera.width
    out = np.empty((3, H, W), np.float32)
    rows = np.arange(H, dtype=np.float64)
    depth_row = np.full(H, np.inf)
    below = rows > camera.cy + 0.5
    depth_row[below] = camera.fy * camera.mount_height / (rows[below] - camera.cy)
    depth_row[depth_row > MAX_GROUND_DEPTH] = np.inf
    g0 = int(np.argmax(np.isfinite(depth_row))) if np.isfinite(depth_row).any() else H
    # Sky: a vertical gradient from the haze at the horizon to the zenith colour.
    t = np.clip((camera.cy - rows[:g0]) / max(camera.cy, 1.0), 0.0, 1.0) ** 0.6
    sky = look.sky_horizon[None, :] * (1 - t[:, None]) + look.sky_top[None, :] * t[:, None]
    out[:, :g0] = sky.T[:, :, None].astype(np.float32)
    if g0 >= H:
        return out, depth_row
    z = depth_row[g0:].astype(np.float32)
    cols = np.arange(W, dtype=np.float32)
    x = (cols[None, :] - camera.cx) * (z[:, None] / camera.fx)
    xc, psi, s_row, valid = centreline_rows(camera, pose, road, s_cam, z.astype(np.float64))
    cos_p = np.cos(psi).astype(np.float32)
    sin_p = np.sin(psi).astype(np.float32)
    dx = x - xc.astype(np.float32)[:, None]
    lat = dx * cos_p[:, None]
    along = s_row.astype(np.float32)[:, None] + dx * sin_p[:, None]
    foot_u = (z / camera.fx)[:, None].astype(np.float32) + np.float32(1e-3)
    foot_s = (z * z / (camera.fy * camera.mount_height)).astype(np.float32)[:, None]
    sec = road.section
    right = lat >= 0
    alat = np.abs(lat)
    edge = np.where(right, np.float32(sec.road_edge(1)), np.float32(sec.road_edge(-1)))
    walk = np.where(right, np.float32(sec.sidewalk_right), np.float32(sec.sidewalk_left))
    # Material per pixel: 0 paving, 1 grass, 2 sidewalk, 3 curb, 4 asphalt.
    mat = np.where(right, np.uint8(sec.verge_grass_right), np.uint8(sec.verge_grass_left))
    beyond = alat - edge
    on_walk = (beyond >= 0) & (beyond < walk)
    mat[on_walk] = 2
    mat[on_walk & (beyond < 0.25)] = 3
    mat[beyond < 0] = 4
    mat[~valid] = 1 if (sec.verge_grass_right or sec.verge_grass_left) else 0
    palette = np.stack([look.paving, look.grass, look.sidewalk, look.curb, look.asphalt]).astype(
        np.float32)
    fine, soft = noise_tiles()
    grain = fine.ravel()[(((along * 6).astype(np.int32) & (TILE - 1)) << 8)
                         | ((lat * 6).astype(np.int32) & (TILE - 1))]
    blotch = soft.ravel()[(((along * 0.7).astype(np.int32) & (TILE - 1)) << 8)
                          | ((lat * 0.7).astype(np.int32) & (TILE - 1))]
    amp = np.array([0.07, 0.18, 0.07, 0.04, 0.07], np.float32)
    shade = 1.0 + 0.06 * grain + amp[mat] * blotch
    # Sidewalk slabs: faint joints every metre along the walk.
    joint = (along - np.floor(along)) < np.maximum(0.05, foot_s)
    shade -= np.float32(0.1) * (joint & (mat == 2))
    mat = mat.astype(np.intp)
    colour = out[:, g0:]  # shaded in place: the ground rows of the output
    for c, tone in enumerate(np.ascontiguousarray(palette.T)):
        np.multiply(tone.take(mat), shade, out=colour[c])
    paint = np.zeros_like(lat)
    lw = sec.lane_width
    if sec.lanes_left and sec.lanes_right:
        centre = _line(lat, 0.0, 0.15, foot_u)
        if not sec.centre_solid:
            centre = centre * _dashes(along, 9.0, 3.0, foot_s)
        paint = np.maximum(paint, centre)
    for k in range(1, sec.lanes_right):
        paint = np.maximum(paint, _line(lat, k * lw, 0.12, foot_u) * _dashes(along, 12.0, 4.0,
                                                                             foot_s))
    for k in range(1, sec.lanes_left):
        paint = np.maximum(paint, _line(lat, -k * lw, 0.12, foot_u) * _dashes(along, 12.0, 4.0,
                                                                              foot_s))
    if sec.edge_lines:
        paint = np.maximum(paint, _line(lat, sec.lanes_right * lw - 0.1, 0.15, foot_u))
        if sec.lanes_left:
            paint = np.maximum(paint, _line(lat, -sec.lanes_left * lw + 0.1, 0.15, foot_u))
    for s0 in crosswalks:
        zebra = (along >= s0) & (along < s0 + 4.0) & (alat < edge - 0.3)
        stripe = _line((lat % 1.2), 0.6, 0.6, foot_u)
        paint = np.maximum(paint, zebra * stripe)
    paint = paint * valid[:, None] * (0.85 + 0.1 * grain)
    for c in range(3):
        colour[c] += paint * (look.marking[c] - colour[c])
    return out, depth_row
