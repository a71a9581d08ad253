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


def _band(slope: np.ndarray, offset: np.ndarray, lat0, lat1, width: int) -> np.ndarray:
    """Flat indices (row * width + column) of the pixels whose lateral offset may lie in
    [lat0, lat1], given ``lat = slope * column + offset`` per row (a pixel of margin).

    Markings cover a few percent of the ground, so they are shaded on these pixels only,
    not on every ground pixel as a dense array would.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        c0 = (lat0 - offset) / slope
        c1 = (lat1 - offset) / slope
    lo = np.ceil(np.fmin(c0, c1)) - 1
    hi = np.floor(np.fmax(c0, c1)) + 1
    ok = np.isfinite(lo) & np.isfinite(hi)
    lo = np.where(ok, np.clip(lo, 0, width), 0).astype(np.int64)
    hi = np.where(ok, np.clip(hi, -1, width - 1), -1).astype(np.int64)
    n = np.maximum(hi - lo + 1, 0)
    row = np.repeat(np.arange(len(n)), n)
    return row * width + lo[row] + (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n))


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


def _tile_index(along: np.ndarray, lat: np.ndarray, scale: float) -> np.ndarray:
    """Flat index into a TILE x TILE noise tile of the ground point (along, lat) * scale."""
    row = (along * np.float32(scale)).astype(np.int32)
    row &= TILE - 1
    row <<= 8
    col = (lat * np.float32(scale)).astype(np.int32)
    col &= TILE - 1
    row |= col
    return row


def _paint_markings(colour: np.ndarray, sec, look: Look, lat: np.ndarray, along: np.ndarray,
                    slope: np.ndarray, offset: np.ndarray, psi: np.ndarray, s_row: np.ndarray,
                    foot_u: np.ndarray, foot_s: np.ndarray, grain: np.ndarray,
                    crosswalks: tuple[float, ...]) -> None:
    """Painted lines and zebra crossings, shaded on the pixels near them only.

    ``colour`` (3, G, W) are the ground rows; ``grain`` their fine noise (paint is worn too).
    Where bands overlap (a zebra over a centre line), the more covering paint wins.
    """
    W = lat.shape[1]
    lat_f, along_f = lat.reshape(-1), along.reshape(-1)
    lw = sec.lane_width
    lines = []  # (lateral centre, width, dash period and length or None)
    if sec.lanes_left and sec.lanes_right:
        lines.append((0.0, 0.15, None if sec.centre_solid else (9.0, 3.0)))
    lines += [(k * lw, 0.12, (12.0, 4.0)) for k in range(1, sec.lanes_right)]
    lines += [(-k * lw, 0.12, (12.0, 4.0)) for k in range(1, sec.lanes_left)]
    if sec.edge_lines:
        lines.append((sec.lanes_right * lw - 0.1, 0.15, None))
        if sec.lanes_left:
            lines.append((-sec.lanes_left * lw + 0.1, 0.15, None))
    half_foot = 0.5 * foot_u.astype(np.float64)
    pixels, covers = [], []
    for centre, width, dashes in lines:
        px = _band(slope, offset, centre - 0.5 * width - half_foot, centre + 0.5 * width +
                   half_foot, W)
        cover = _line(lat_f[px], centre, width, foot_u[px // W])
        if dashes is not None:
            cover = cover * _dashes(along_f[px], *dashes, foot_s[px // W])
        pixels.append(px)
        covers.append(cover)
    e_l, e_r = sec.road_edge(-1), sec.road_edge(1)
    for s0 in crosswalks:
        # Rows whose stretch of road can reach [s0, s0 + 4) (along = s_row + lat tan(psi)).
        reach = max(e_l, e_r) * np.abs(np.tan(psi))
        near = (s_row - reach < s0 + 4.0) & (s_row + reach >= s0)
        px = _band(np.where(near, slope, np.nan), offset, -(e_l - 0.3), e_r - 0.3, W)
        lat_px, along_px = lat_f[px], along_f[px]
        edge = np.where(lat_px >= 0, np.float32(e_r), np.float32(e_l))
        zebra = (along_px >= s0) & (along_px < s0 + 4.0) & (np.abs(lat_px) < edge - 0.3)
        pixels.append(px)
        covers.append(zebra * _line(lat_px % 1.2, 0.6, 0.6, foot_u[px // W]))
    if not pixels:
        return
    px = np.concatenate(pixels)
    cover = np.concatenate(covers).astype(np.float32)
    order = np.argsort(px, kind="stable")
    px, cover = px[order], cover[order]
    first = np.flatnonzero(np.concatenate([[True], px[1:] != px[:-1]]))
    hit = px[first]
    cover = np.maximum.reduceat(cover, first) * (0.85 + 0.1 * grain.reshape(-1)[hit])
    for c in range(3):
        plane = colour[c].reshape(-1)  # a view: the ground rows of one output plane
        plane[hit] += cover * (look.marking[c] - plane[hit])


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
    xc, psi, s_row, valid = centreline_rows(camera, pose, road, s_cam, z.astype(np.float64))
    # On each row (the camera is level) a pixel's lateral offset from the centreline and its
    # arc length are affine in its column: lat = slope * column + offset, along likewise.
    # slope > 0 on the rows of the visible stretch, whose heading stays within 80 degrees
    # of the camera's (see centreline_rows).
    ratio = z.astype(np.float64) / camera.fx
    slope = ratio * np.cos(psi)
    offset = -(camera.cx * ratio + xc) * np.cos(psi)
    cols = np.arange(W, dtype=np.float32)
    lat = cols * slope.astype(np.float32)[:, None]
    lat += offset.astype(np.float32)[:, None]
    along = cols * (ratio * np.sin(psi)).astype(np.float32)[:, None]
    along += (s_row - (camera.cx * ratio + xc) * np.sin(psi)).astype(np.float32)[:, None]
    foot_u = (z / camera.fx).astype(np.float32) + np.float32(1e-3)
    foot_s = (z * z / (camera.fy * camera.mount_height)).astype(np.float32)
    slope[~valid] = np.nan  # rows beyond the visible stretch: no runs, no paint
    sec = road.section
    # Material per pixel: 0 paving, 1 grass, 2 sidewalk, 3 curb, 4 asphalt. Across a row it
    # changes at lateral offsets only (verge, sidewalk, curb, asphalt, curb, sidewalk,
    # verge), so each row is a few runs: material changes scattered at the columns where
    # they start, then summed along the row.
    e_l, e_r = sec.road_edge(-1), sec.road_edge(1)
    w_l, w_r = sec.sidewalk_left, sec.sidewalk_right
    steps = [(-e_l - w_l, 2), (-e_l - min(w_l, 0.25), 3), (-e_l, 4), (e_r, 3),
             (e_r + min(w_r, 0.25), 2), (e_r + w_r, int(sec.verge_grass_right))]
    runs = np.zeros((len(z), W + 1), np.intp)
    runs[:, 0] = int(sec.verge_grass_left)
    previous = int(sec.verge_grass_left)
    g_rows = np.arange(len(z))
    for lat_k, material in steps:
        with np.errstate(invalid="ignore"):
            col = np.ceil((lat_k - offset) / slope)
        ok = np.isfinite(col)
        np.add.at(runs, (g_rows[ok], np.clip(col[ok], 0, W).astype(np.intp)),
                  material - previous)
        previous = material
    runs[~valid] = 0
    runs[~valid, 0] = 1 if (sec.verge_grass_right or sec.verge_grass_left) else 0
    mat = np.cumsum(runs[:, :W], axis=1)
    palette = np.stack([look.paving, look.grass, look.sidewalk, look.curb, look.asphalt]).astype(
        np.float32)
    fine, soft = noise_tiles()
    grain = fine.reshape(-1).take(_tile_index(along, lat, 6.0))
    shade = grain * np.float32(0.06)
    shade += np.float32(1)
    blotch = soft.reshape(-1).take(_tile_index(along, lat, 0.7))  # soft blotches
    blotch *= np.array([0.07, 0.18, 0.07, 0.04, 0.07], np.float32).take(mat)
    shade += blotch
    # Sidewalk slabs: faint joints every metre along the walk.
    walk = np.flatnonzero(mat == 2)
    walk_along = along.reshape(-1)[walk]
    joint = (walk_along - np.floor(walk_along)) < np.maximum(0.05, foot_s[walk // W])
    shade.reshape(-1)[walk[joint]] -= np.float32(0.1)
    colour = out[:, g0:]  # shaded in place: the ground rows of the output
    for c, tone in enumerate(np.ascontiguousarray(palette.T)):
        np.multiply(tone.take(mat), shade, out=colour[c])
    _paint_markings(colour, sec, look, lat, along, slope, offset, psi, s_row, foot_u, foot_s,
                    grain, crosswalks)
    return out, depth_row
