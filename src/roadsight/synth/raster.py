"""A z-buffered rasterizer for convex faces, in vectorized numpy.

A convex face covers one span of columns on each of its rows, found from its edge functions
for all faces and rows at once; depth is interpolated as 1/z, which is affine in screen
space for a planar face. Small faces (most of them: far trees, wheels, limbs) are expanded
to one fragment per covered pixel centre and depth-tested together; large faces are drawn
one by one on their bounding box, nearest first, and skipped when their box is already
covered by nearer surfaces. Culling, projection, shading and the plane/edge coefficients of
all faces are computed at once. While drawing, every labelled object also accumulates the
mask of its own pixels as if it were alone in the world — the amodal mask its label box
and occlusion level come from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roadsight.synth.camera import Camera
from roadsight.synth.mesh import Mesh, concat

NEAR = 0.15  # metres: faces are clipped against this plane before projection
BACKGROUND = -1  # face index of pixels that show the road plane or the sky
SMALL = 30  # faces whose box is smaller than this (px) both ways are drawn in one batch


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


def _span_coefficients(faces: np.ndarray, start, count, edges) -> tuple[np.ndarray, ...]:
    """(P, k) coefficients of each edge's column bound ``u = b v + c`` on a row ``v``.

    Edge E = a u + b' v + c' >= 0 bounds u from below where a > 0 (u >= -(b' v + c') / a) and
    from above where a < 0; the other entries (and the padding up to k corners) are NaN,
    which ``fmax``/``fmin`` skip. Also (P, k) ``level_b, level_c`` of the level edges (a = 0:
    a row is outside where b' v + c' < 0; 0 v + 1 elsewhere, which never excludes a row) and
    (P,) whether a face has a level edge at all.
    """
    ea, eb, ec = edges
    slot = np.arange(int(count[faces].max()))
    real = slot[None, :] < count[faces][:, None]
    vidx = np.where(real, start[faces][:, None] + slot[None, :], 0)
    a, b, c = ea[vidx], eb[vidx], ec[vidx]
    level = real & (np.abs(a) < 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope, offset = -b / a, -c / a
    lower, upper = real & (a > 0) & ~level, real & (a < 0) & ~level
    return (np.where(lower, slope, np.nan), np.where(lower, offset, np.nan),
            np.where(upper, slope, np.nan), np.where(upper, offset, np.nan),
            np.where(level, b, 0.0), np.where(level, c, 1.0), level.any(axis=1))


def _spans(faces: np.ndarray, box, start, count, edges, plane, rows: np.ndarray):
    """Per-row inside spans of the convex faces ``faces``, all at once.

    A convex face covers one span [lo, hi] of each of its rows: the columns where every edge
    function is >= 0. Solving that for every (face, row) pair in one broadcast leaves the
    drawing only the depth test. Faces of up to four corners (nearly all) are solved apart
    from the rest, so that the few octagons (wheels) do not pad every quad to eight edges.
    Returns, per row of the stacked faces (face by face, top to bottom): float32 lo, hi (NaN
    or lo > hi: an empty row), the row part of 1/z (pb v + pc), the row's index into
    ``faces`` and its image row; and each face's first row in the stack.
    """
    y0, y1 = (b[faces] for b in box)
    heights = y1 - y0 + 1
    first_row = (np.cumsum(heights) - heights).astype(np.int64)
    n_rows = int(heights.sum())
    owner = np.repeat(np.arange(len(faces)), heights)
    vs = rows[np.arange(n_rows) - first_row[owner] + y0[owner]]
    lo = np.empty(n_rows, np.float32)
    hi = np.empty(n_rows, np.float32)
    corners = count[faces]
    local = np.empty(len(faces), np.int64)
    for mine in (corners <= 4, corners > 4):
        if not mine.any():
            continue
        local[mine] = np.arange(int(mine.sum()))
        part = np.flatnonzero(mine[owner])
        lo_b, lo_c, hi_b, hi_c, level_b, level_c, has_level = _span_coefficients(
            faces[mine], start, count, edges)
        at, v = local[owner[part]], vs[part, None]
        lo[part] = np.fmax.reduce(lo_b[at] * v + lo_c[at], axis=1)
        span_hi = np.fmin.reduce(hi_b[at] * v + hi_c[at], axis=1)
        with_level = has_level[at]
        if with_level.any():
            w = np.flatnonzero(with_level)
            out = ((level_b[at[w]] * v[w] + level_c[at[w]]) < 0).any(axis=1)
            span_hi[w[out]] = -np.inf
        hi[part] = span_hi
    pb, pc = plane
    row_iz = (pb[faces][owner] * vs + pc[faces][owner]).astype(np.float32)
    return lo, hi, row_iz, owner, vs.astype(np.int64), first_row


def _draw_small(faces: np.ndarray, box, start, count, edges, plane, obj, face_buf, inv_depth,
                masks) -> None:
    """Rasterize many small faces at once: their row spans become fragments, then depth.

    Per-face Python overhead dominates for faces of a few pixels (far trees, wheels, limbs),
    so they are expanded to fragments together — one per covered pixel centre, straight from
    the integer spans — and depth-tested against the buffer as a whole. The z-buffer is a
    maximum of 1/z, so the result does not depend on the order in which faces are drawn.
    """
    if len(faces) == 0:
        return
    W = face_buf.shape[1]
    x0, x1, y0, y1 = box
    # Faces grouped by object, so that each object's fragments are one run (amodal masks).
    faces = faces[np.argsort(obj[faces], kind="stable")]
    pa, pb, pc = plane
    lo, hi, row_iz, owner, v, _ = _spans(faces, (y0, y1), start, count, edges, (pb, pc),
                                         np.arange(face_buf.shape[0], dtype=np.float64))
    f_row = faces[owner]
    drawn = lo <= hi  # False on empty rows (NaN bounds too)
    c0 = np.maximum(np.ceil(np.where(drawn, lo, 0)), x0[f_row]).astype(np.int64)
    c1 = np.minimum(np.floor(np.where(drawn, hi, -1)), x1[f_row]).astype(np.int64)
    n = np.maximum(c1 - c0 + 1, 0)
    total = int(n.sum())
    if total == 0:
        return
    row = np.repeat(np.arange(len(n)), n)
    px = c0[row] + (np.arange(total) - np.repeat(np.cumsum(n) - n, n))
    py = v[row]
    f = f_row[row]
    iz = (pa[f] * px + row_iz[row]).astype(np.float32)
    pix = py * W + px
    # Depth test of all fragments at once: the buffer becomes the maximum 1/z per pixel
    # (``maximum.at`` handles repeated pixels); a fragment wins where it beat the old buffer
    # and equals the new one. Among equal winners the last assignment stays, deterministic.
    flat_z = inv_depth.reshape(-1)
    before = flat_z[pix]
    np.maximum.at(flat_z, pix, iz)
    win = (iz > before) & (iz == flat_z[pix])
    face_buf.reshape(-1)[pix[win]] = f[win]
    o = obj[f]
    cuts = np.flatnonzero(np.diff(o)) + 1
    for a, b in zip([0, *cuts.tolist()], [*cuts.tolist(), total], strict=True):
        ob = int(o[a])
        if ob >= 0:
            ox, oy, m = masks[ob]
            m[py[a:b] - oy, px[a:b] - ox] = True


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
    small = live & (extent < SMALL)
    _draw_small(np.flatnonzero(small), (x0, x1, y0, y1), start, mesh.count, (ea, eb, ec),
                (pa, pb, pc), obj, face_buf, inv_depth, masks)
    cols = np.arange(W, dtype=np.float32)
    # Large faces front to back (nearest corner first): a face behind everything already
    # drawn in its box is then skipped after one look at the z-buffer, and scenery hidden
    # behind nearer walls is common.
    near_iz = 1.0 / np.minimum.reduceat(V[:, 2], start)
    big = np.flatnonzero(live & ~small)
    big = big[np.argsort(-near_iz[big], kind="stable")]
    lo, hi, row_iz, _, _, first_row = _spans(big, (y0, y1), start, mesh.count, (ea, eb, ec),
                                             (pb, pc), np.arange(H, dtype=np.float32))
    # Python scalars: indexing numpy arrays one element at a time is slow in this loop.
    loop = zip(big.tolist(), x0[big].tolist(), (x1[big] + 1).tolist(), y0[big].tolist(),
               (y1[big] + 1).tolist(), first_row.tolist(), pa[big].astype(np.float32),
               obj[big].tolist(), near_iz[big].tolist(), strict=True)
    lo, hi, row_iz = lo[:, None], hi[:, None], row_iz[:, None]
    for f, fx0, fx1, fy0, fy1, r0, pa_f, o, iz_max in loop:
        zb = inv_depth[fy0:fy1, fx0:fx1]
        if o < 0 and zb.min() >= iz_max:
            continue  # hidden: no pixel of the face can be nearer than what is drawn
        us = cols[None, fx0:fx1]
        r = slice(r0, r0 + fy1 - fy0)
        inside = (us >= lo[r]) & (us <= hi[r])
        iz = pa_f * us + row_iz[r]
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
    # Shifted by one so that the background (-1) counts into a bin of its own, dropped.
    face_pixels = np.bincount((face_buf + 1).ravel(), minlength=mesh.n_faces + 1)[1:]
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
