"""A z-buffered scanline-free rasterizer for convex faces, in vectorized numpy.

Every face is rasterized inside its own screen bounding box with edge functions evaluated on
the pixel centres of that box (one broadcast for all edges), and depth is interpolated as
1/z, which is affine in screen space for a planar face. Culling, projection, shading and the
plane/edge coefficients of all faces are computed at once; the Python loop only visits faces
that survive culling. While drawing, every labelled object also accumulates the mask of its
own pixels as if it were alone in the world — the amodal mask its label box and occlusion
level come from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadsight.synth.camera import Camera
from roadsight.synth.mesh import Mesh, concat

NEAR = 0.15  # metres: faces are clipped against this plane before projection
BACKGROUND = -1  # face index of pixels that show the road plane or the sky
SMALL = (6, 14, 30)  # faces whose box fits these sizes (px) are drawn in batches, per size


@dataclass
class Layer:
    """A mesh in camera coordinates and the object it belongs to.

    ``obj`` >= 0 names a labelled object (its amodal mask is tracked); -1 is clutter.
    """

    mesh: Mesh
    obj: int = -1


@dataclass
class ObjectCoverage:
    """What the renderer saw of one labelled object.

    alone_box: (x1, y1, x2, y2) inclusive pixel bounds of its mask rendered alone, or None when
    it covers no pixel centre; alone_pixels: that mask's size; extent: (x1, y1, x2, y2) of its
    projected corners before clipping to the image (for truncation); visible_pixels: pixels it
    owns in the final z-buffer.
    """

    alone_box: tuple[int, int, int, int] | None
    alone_pixels: int
    extent: tuple[float, float, float, float] | None
    visible_pixels: int = 0


@dataclass
class Raster:
    """Buffers of one render. ``face`` indexes the arrays of the face table."""

    face: np.ndarray  # (H, W) int32, BACKGROUND where nothing was drawn
    inv_depth: np.ndarray  # (H, W) float32 1/z of the drawn surface (0 where nothing)
    face_colour: np.ndarray  # (F, 3) float32 shaded colour of each face
    face_kind: np.ndarray  # (F,) int8
    face_obj: np.ndarray  # (F,) int32
    face_normal: np.ndarray  # (F, 3)
    face_point: np.ndarray  # (F, 3) a corner of each face (texture origin)
    face_yrange: np.ndarray  # (F, 2) min/max y of each face's corners
    face_box: np.ndarray  # (F, 4) x0, y0, x1, y1 inclusive pixel box (clipped; empty if x0 > x1)
    face_depth: np.ndarray  # (F,) mean z of each face's corners
    face_pixels: np.ndarray  # (F,) pixels each face shows in the final image
    coverage: dict[int, ObjectCoverage]


def _empty(face_buf: np.ndarray, inv_depth: np.ndarray) -> Raster:
    z = np.zeros((0, 3))
    return Raster(face_buf, inv_depth, np.zeros((0, 3), np.float32), np.zeros(0, np.int8),
                  np.zeros(0, np.int32), z, z, np.zeros((0, 2)), np.zeros((0, 4), np.int64),
                  np.zeros(0), np.zeros(0, np.int64), {})


def _clip_near(poly: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clip of a 3D polygon to z >= NEAR."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina, inb = a[2] >= NEAR, b[2] >= NEAR
        if ina:
            out.append(a)
        if ina != inb:
            t = (NEAR - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out) if len(out) >= 3 else np.zeros((0, 3))


def _clip_faces(mesh: Mesh, obj: np.ndarray) -> tuple[Mesh, np.ndarray]:
    """Drop faces behind the near plane and clip those that cross it."""
    zmin = np.minimum.reduceat(mesh.vertices[:, 2], mesh.start)
    zmax = np.maximum.reduceat(mesh.vertices[:, 2], mesh.start)
    keep = zmin >= NEAR
    cross = (zmax >= NEAR) & ~keep
    parts = [_subset(mesh, np.flatnonzero(keep))]
    objs = [obj[keep]]
    for f in np.flatnonzero(cross):
        s, c = mesh.start[f], mesh.count[f]
        poly = _clip_near(mesh.vertices[s:s + c])
        if len(poly) < 3:
            continue
        parts.append(Mesh(poly, np.zeros(1, np.int64), np.array([len(poly)]), mesh.colour[f:f + 1],
                          mesh.kind[f:f + 1], mesh.normal[f:f + 1]))
        objs.append(obj[f:f + 1])
    return concat(parts), np.concatenate(objs)


def _subset(mesh: Mesh, faces: np.ndarray) -> Mesh:
    """The faces ``faces`` of ``mesh`` with a compacted vertex array."""
    if len(faces) == 0:
        return Mesh.empty()
    counts = mesh.count[faces]
    starts = mesh.start[faces]
    idx = np.repeat(starts - np.cumsum(np.concatenate([[0], counts[:-1]])), counts) + np.arange(
        counts.sum())
    new_start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return Mesh(mesh.vertices[idx], new_start, counts, mesh.colour[faces], mesh.kind[faces],
                mesh.normal[faces])


def _edge_table(faces: np.ndarray, start, count, edges) -> tuple[np.ndarray, ...]:
    """(P, k) edge coefficients of ``faces``; padding edges are 0*u + 0*v + 1 >= 0 (inside)."""
    ea, eb, ec = edges
    slot = np.arange(int(count[faces].max()))
    real = slot[None, :] < count[faces][:, None]
    vidx = np.where(real, start[faces][:, None] + slot[None, :], 0)
    return (np.where(real, ea[vidx], 0.0), np.where(real, eb[vidx], 0.0),
            np.where(real, ec[vidx], 1.0))


def _draw_small(faces: np.ndarray, size: int, box, start, count, edges, plane, obj, face_buf,
                inv_depth, masks) -> None:
    """Rasterize many small faces at once: (P, size, size) pixel grids, then resolve depth.

    Per-face Python overhead dominates for faces of a few pixels (far trees, wheels, limbs),
    so they are expanded to fragments together; the nearest fragment per pixel is found by
    sorting, then depth-tested against the buffer as a whole. The z-buffer is a minimum, so
    the result does not depend on the order in which faces are drawn.
    """
    if len(faces) == 0:
        return
    W = face_buf.shape[1]
    x0, x1, y0, y1 = (b[faces] for b in box)
    A, B, C = _edge_table(faces, start, count, edges)
    k = A.shape[1]
    g = np.arange(size)
    u = (x0[:, None] + g[None, :]).astype(np.float64)  # (P, S)
    v = (y0[:, None] + g[None, :]).astype(np.float64)
    inside = np.ones((len(faces), size, size), bool)
    for j in range(k):
        inside &= (A[:, j, None, None] * u[:, None, :] + (B[:, j, None] * v + C[:, j, None])[
            :, :, None]) >= 0
    inside &= (g[None, None, :] <= (x1 - x0)[:, None, None]) & (g[None, :, None] <= (y1 - y0)[
        :, None, None])
    p, iy, ix = np.nonzero(inside)
    if len(p) == 0:
        return
    f = faces[p]
    px, py = x0[p] + ix, y0[p] + iy
    pa, pb, pc = plane
    iz = (pa[f] * px + pb[f] * py + pc[f]).astype(np.float32)
    pix = py * W + px
    # Sort by (pixel, 1/z) as one int64 key: the float's bits, made monotone for negatives,
    # below the pixel index. Stable, so it orders exactly as a lexsort would, at half the cost.
    bits = iz.view(np.int32).astype(np.int64)
    bits ^= (bits >> 31) & 0x7FFFFFFF
    order = np.argsort((pix.astype(np.int64) << 32) + (bits + 2**31), kind="stable")
    pix_s, iz_s, f_s = pix[order], iz[order], f[order]
    last = np.ones(len(pix_s), bool)
    last[:-1] = pix_s[1:] != pix_s[:-1]
    pix_s, iz_s, f_s = pix_s[last], iz_s[last], f_s[last]
    flat_z = inv_depth.reshape(-1)
    win = iz_s > flat_z[pix_s]
    flat_z[pix_s[win]] = iz_s[win]
    face_buf.reshape(-1)[pix_s[win]] = f_s[win]
    o = obj[f]
    for ob in np.unique(o[o >= 0]):
        sel = o == ob
        ox, oy, m = masks[int(ob)]
        m[py[sel] - oy, px[sel] - ox] = True


def _spans(faces: np.ndarray, box, start, count, edges, plane, rows: np.ndarray):
    """Per-row inside spans of the large faces ``faces``, all at once.

    A convex face covers one span [lo, hi] of each of its rows: the columns where every edge
    function is >= 0. Solving that for every (face, row) pair in one broadcast leaves the
    per-face loop of the rasterizer only the depth test. Returns float32 lo, hi and the
    row part of 1/z (pb v + pc) per row of the stacked faces, and each face's first row.
    """
    y0, y1 = (b[faces] for b in box)
    heights = y1 - y0 + 1
    first_row = (np.cumsum(heights) - heights).astype(np.int64)
    if len(faces) == 0:
        empty = np.zeros(0, np.float32)
        return empty, empty, empty, first_row
    pb, pc = plane
    A, B, C = _edge_table(faces, start, count, edges)
    owner = np.repeat(np.arange(len(faces)), heights)
    vs = rows[np.arange(int(heights.sum())) - first_row[owner] + y0[owner]]
    A = A[owner]
    rest = B[owner] * vs[:, None] + C[owner]  # (R, k): edge value at u = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = -rest / A
    lo = np.where(A > 0, bound, -np.inf).max(axis=1)
    hi = np.where(A < 0, bound, np.inf).min(axis=1)
    dead = ((np.abs(A) < 1e-12) & (rest < 0)).any(axis=1)
    hi[dead] = -np.inf
    row_iz = (pb[faces][owner] * vs + pc[faces][owner]).astype(np.float32)
    return lo.astype(np.float32), hi.astype(np.float32), row_iz, first_row


def rasterize(camera: Camera, layers: list[Layer], shade) -> Raster:
    """Draw ``layers`` into a z-buffer.

    ``shade(normals, colours, depths) -> colours`` lights (and fogs) every face once.
    """
    H, W = camera.height, camera.width
    face_buf = np.full((H, W), BACKGROUND, np.int32)
    inv_depth = np.zeros((H, W), np.float32)
    layers = [layer for layer in layers if layer.mesh.n_faces]
    if not layers:
        return _empty(face_buf, inv_depth)
    mesh = concat([layer.mesh for layer in layers])
    obj = np.concatenate([np.full(layer.mesh.n_faces, layer.obj, np.int32) for layer in layers])
    # Back faces: the camera sits at the origin, so a face is seen when n . v0 < 0.
    front = np.einsum("ij,ij->i", mesh.normal, mesh.vertices[mesh.start]) < 0
    mesh, obj = _subset(mesh, np.flatnonzero(front)), obj[front]
    if mesh.n_faces == 0:
        return _empty(face_buf, inv_depth)
    mesh, obj = _clip_faces(mesh, obj)
    V = mesh.vertices
    uv = camera.project(V)
    start = mesh.start
    umin = np.minimum.reduceat(uv[:, 0], start)
    umax = np.maximum.reduceat(uv[:, 0], start)
    vmin = np.minimum.reduceat(uv[:, 1], start)
    vmax = np.maximum.reduceat(uv[:, 1], start)
    coverage: dict[int, ObjectCoverage] = {}
    for o in np.unique(obj[obj >= 0]):
        sel = obj == o
        coverage[int(o)] = ObjectCoverage(None, 0, (float(umin[sel].min()), float(vmin[sel].min()),
                                                    float(umax[sel].max()),
                                                    float(vmax[sel].max())))
    # Integer pixel-centre ranges covered by each face's box, clipped to the image.
    x0 = np.maximum(np.ceil(umin), 0).astype(np.int64)
    x1 = np.minimum(np.floor(umax), W - 1).astype(np.int64)
    y0 = np.maximum(np.ceil(vmin), 0).astype(np.int64)
    y1 = np.minimum(np.floor(vmax), H - 1).astype(np.int64)
    # Edge functions E(q) = (p1 - p0) x (q - p0) for every edge of every face.
    nxt = np.arange(len(V)) + 1
    last = start + mesh.count - 1
    nxt[last] = start
    d = uv[nxt] - uv
    ea, eb = -d[:, 1], d[:, 0]
    ec = d[:, 1] * uv[:, 0] - d[:, 0] * uv[:, 1]
    area = np.add.reduceat(uv[:, 0] * uv[nxt, 1] - uv[nxt, 0] * uv[:, 1], start)
    sign = np.repeat(np.sign(area), mesh.count)
    ea, eb, ec = ea * sign, eb * sign, ec * sign
    # 1/z = (n . r(u, v)) / (n . p0) with r = ((u - cx)/fx, (v - cy)/fy, 1): affine in (u, v).
    n = mesh.normal
    dist = np.einsum("ij,ij->i", n, V[start])
    pa = n[:, 0] / camera.fx / dist
    pb = n[:, 1] / camera.fy / dist
    pc = (n[:, 2] - n[:, 0] * camera.cx / camera.fx - n[:, 1] * camera.cy / camera.fy) / dist
    live = (x0 <= x1) & (y0 <= y1) & (np.abs(area) > 1e-9)
    masks: dict[int, tuple[int, int, np.ndarray]] = {}
    for o in coverage:
        sel = live & (obj == o)
        if sel.any():
            ox, oy = int(x0[sel].min()), int(y0[sel].min())
            masks[o] = (ox, oy, np.zeros((int(y1[sel].max()) - oy + 1,
                                          int(x1[sel].max()) - ox + 1), bool))
    extent = np.maximum(x1 - x0, y1 - y0)
    small = live & (extent < SMALL[-1])
    lower = -1
    for size in SMALL:
        tier = small & (extent < size) & (extent >= lower)
        _draw_small(np.flatnonzero(tier), size, (x0, x1, y0, y1), start, mesh.count,
                    (ea, eb, ec), (pa, pb, pc), obj, face_buf, inv_depth, masks)
        lower = size
    cols = np.arange(W, dtype=np.float32)
    big = np.flatnonzero(live & ~small)
    lo, hi, row_iz, first_row = _spans(big, (y0, y1), start, mesh.count, (ea, eb, ec),
                                       (pb, pc), np.arange(H, dtype=np.float32))
    # Python scalars: indexing numpy arrays one element at a time is slow in this loop.
    loop = zip(big.tolist(), x0[big].tolist(), (x1[big] + 1).tolist(), y0[big].tolist(),
               (y1[big] + 1).tolist(), first_row.tolist(), pa[big].astype(np.float32),
               obj[big].tolist(), strict=True)
    lo, hi, row_iz = lo[:, None], hi[:, None], row_iz[:, None]
    for f, fx0, fx1, fy0, fy1, r0, pa_f, o in loop:
        us = cols[None, fx0:fx1]
        r = slice(r0, r0 + fy1 - fy0)
        inside = (us >= lo[r]) & (us <= hi[r])
        iz = pa_f * us + row_iz[r]
        zb = inv_depth[fy0:fy1, fx0:fx1]
        win = inside & (iz > zb)
        np.copyto(zb, iz, where=win)
        np.copyto(face_buf[fy0:fy1, fx0:fx1], f, where=win)
        if o >= 0:
            ox, oy, m = masks[o]
            m[fy0 - oy:fy1 - oy, fx0 - ox:fx1 - ox] |= inside
    for o, (ox, oy, m) in masks.items():
        cov = coverage[o]
        cov.alone_pixels = int(m.sum())
        if cov.alone_pixels:
            ys = np.flatnonzero(m.any(axis=1))
            xs = np.flatnonzero(m.any(axis=0))
            cov.alone_box = (ox + int(xs[0]), oy + int(ys[0]), ox + int(xs[-1]),
                             oy + int(ys[-1]))
    face_obj = obj.astype(np.int32)
    face_pixels = np.bincount(face_buf[face_buf >= 0], minlength=mesh.n_faces)
    owned = face_obj >= 0
    counts = np.bincount(face_obj[owned], weights=face_pixels[owned],
                         minlength=max(coverage, default=-1) + 1)
    for o, cov in coverage.items():
        cov.visible_pixels = int(counts[o])
    yr = np.stack([np.minimum.reduceat(V[:, 1], start), np.maximum.reduceat(V[:, 1], start)], 1)
    depth = np.add.reduceat(V[:, 2], start) / mesh.count
    return Raster(face_buf, inv_depth, shade(mesh.normal, mesh.colour, depth), mesh.kind,
                  face_obj, mesh.normal, V[start], yr, np.stack([x0, y0, x1, y1], 1), depth,
                  face_pixels, coverage)


def fill_convex(mask: np.ndarray, uv: np.ndarray) -> None:
    """OR the pixel centres covered by the convex screen polygon ``uv`` (k, 2) into ``mask``."""
    H, W = mask.shape
    x0 = max(int(np.ceil(uv[:, 0].min())), 0)
    x1 = min(int(np.floor(uv[:, 0].max())), W - 1)
    y0 = max(int(np.ceil(uv[:, 1].min())), 0)
    y1 = min(int(np.floor(uv[:, 1].max())), H - 1)
    if x0 > x1 or y0 > y1:
        return
    p = uv
    q = np.roll(uv, -1, axis=0)
    area = float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))
    if abs(area) < 1e-9:
        return
    d = (q - p) * np.sign(area)
    # Edge k: -d_y (u - p_x) + d_x (v - p_y) >= 0, solved per row for the span of u.
    vs = np.arange(y0, y1 + 1, dtype=np.float64)
    A = -d[:, 1, None]
    rest = d[:, 0, None] * (vs[None, :] - p[:, 1, None]) + d[:, 1, None] * p[:, 0, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = -rest / A
    lo = np.ceil(np.where(A > 0, bound, -np.inf).max(axis=0))
    hi = np.floor(np.where(A < 0, bound, np.inf).min(axis=0))
    dead = ((np.abs(A) < 1e-12) & (rest < 0)).any(axis=0)
    hi[dead] = -np.inf
    us = np.arange(x0, x1 + 1, dtype=np.float64)
    mask[y0:y1 + 1, x0:x1 + 1] |= (us[None, :] >= lo[:, None]) & (us[None, :] <= hi[:, None])


def convex_hull(points: np.ndarray) -> np.ndarray:
    """(k, 2) counter-clockwise hull of a few 2D points (Andrew's monotone chain)."""
    pts = points[np.lexsort((points[:, 1], points[:, 0]))]
    if len(pts) < 3:
        return pts

    def half(seq: np.ndarray) -> list[np.ndarray]:
        chain: list[np.ndarray] = []
        for p in seq:
            while len(chain) >= 2 and ((chain[-1][0] - chain[-2][0]) * (p[1] - chain[-2][1])
                                       - (chain[-1][1] - chain[-2][1]) * (p[0] - chain[-2][0])
                                       ) <= 0:
                chain.pop()
            chain.append(p)
        return chain

    lower = half(pts)
    upper = half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])
