"""Anchor shapes (k-means over ground-truth sizes) and the anchor grid on each feature map.

Anchor shapes are (w, h) in network-input pixels. With several prediction maps at different
strides, the shapes are shared out by scale: the finest stride takes the smallest shapes
(SSD's rule, with the document's k-means shapes instead of SSD's hand-set scales).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

# SqueezeDet's 9 KITTI anchors (w, h) for a 1248×384 input (kitti-object-eval.md).
SQUEEZEDET_ANCHORS = [[36, 37], [366, 174], [115, 59], [162, 87], [38, 90], [258, 173],
                      [224, 108], [78, 170], [72, 43]]


def iou_wh(wh: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """IoU of boxes and centroids placed on a common centre: ``(N, 2), (K, 2) -> (N, K)``."""
    inter = (np.minimum(wh[:, None, 0], centroids[None, :, 0])
             * np.minimum(wh[:, None, 1], centroids[None, :, 1]))
    union = (wh[:, 0] * wh[:, 1])[:, None] + (centroids[:, 0] * centroids[:, 1])[None] - inter
    return inter / union


def _distance(wh: np.ndarray, centroids: np.ndarray, metric: str) -> np.ndarray:
    if metric == "iou":
        # YOLOv2's distance: 1 - IoU, so a big box is not "far" just for being big.
        return 1.0 - iou_wh(wh, centroids)
    if metric == "euclidean":
        return np.linalg.norm(wh[:, None, :] - centroids[None, :, :], axis=2)
    raise ValueError(f"unknown k-means distance {metric!r} (iou or euclidean)")


def anchors_kmeans(wh: np.ndarray, k: int, metric: str = "iou", seed: int = 0,
                   iterations: int = 300, restarts: int = 1) -> np.ndarray:
    """k-means (k-means++ seeding, Lloyd updates) of box sizes ``(N, 2)``; ``(k, 2)`` by area.

    ``restarts`` > 1 keeps the best of that many runs (seeds ``seed``, ``seed + 1``, ...) by the
    k-means objective (mean distance of each box to its centroid), as scikit-learn's
    ``n_init``: one start lands in a local optimum that depends on its seed. Training keeps one
    start with the run's seed: on kitti-fewshot-cpu (then with warm-up 20) the best-of-10
    anchors (mean best IoU 0.762 on the synthetic labels, against 0.749 / 0.761 / 0.743 for
    seeds 0 / 1 / 2) did not make a better detector (Car Moderate out of fold
    27.70 / 8.59 / 14.26 against 26.11 / 22.73 / 9.89).
    """
    wh = np.asarray(wh, dtype=np.float64).reshape(-1, 2)
    # A box without area (a label clipped to a line at the image edge) is no anchor shape,
    # and two of them make 1 - IoU a 0/0: k-means++ then drew from NaN probabilities.
    wh = wh[(wh > 0).all(axis=1)]
    if len(wh) < k:
        raise ValueError(f"k-means needs at least k={k} boxes with an area, got {len(wh)}")
    if restarts < 1:
        raise ValueError(f"k-means restarts: {restarts}; at least 1")
    runs = [_lloyd(wh, k, metric, np.random.default_rng(seed + i), iterations)
            for i in range(restarts)]
    # min() keeps the first of equal objectives, so the result is the same on every machine.
    centroids = min(runs, key=lambda c: float(_objective(wh, c, metric)))
    return centroids[np.argsort(centroids[:, 0] * centroids[:, 1])]


def _objective(wh: np.ndarray, centroids: np.ndarray, metric: str) -> float:
    """What Lloyd's updates lower: the mean distance (squared for Euclidean) to the nearest
    centroid."""
    nearest = _distance(wh, centroids, metric).min(axis=1)
    return float((nearest ** 2 if metric == "euclidean" else nearest).mean())


def _lloyd(wh: np.ndarray, k: int, metric: str, rng: np.random.Generator, iterations: int
           ) -> np.ndarray:
    """One k-means run from a k-means++ start drawn with ``rng``."""
    centroids = wh[[rng.integers(len(wh))]]
    while len(centroids) < k:
        nearest = _distance(wh, centroids, metric).min(axis=1) ** 2
        if nearest.sum() == 0:
            centroids = np.vstack([centroids, wh[rng.integers(len(wh))]])
            continue
        centroids = np.vstack([centroids, wh[rng.choice(len(wh), p=nearest / nearest.sum())]])
    assign = np.full(len(wh), -1)
    for _ in range(iterations):
        dist = _distance(wh, centroids, metric)
        new = dist.argmin(axis=1)
        if np.array_equal(new, assign):
            break
        assign = new
        for j in range(k):
            members = wh[assign == j]
            # An emptied cluster restarts at the worst-served box instead of dying.
            centroids[j] = members.mean(axis=0) if len(members) else wh[dist.min(axis=1).argmax()]
    return centroids


def mean_best_iou(wh: np.ndarray, anchors: np.ndarray) -> float:
    """Average over boxes of the best anchor IoU: how well the shapes cover the data."""
    return float(iou_wh(np.asarray(wh, np.float64), np.asarray(anchors, np.float64))
                 .max(axis=1).mean())


def split_anchors_by_scale(anchors: list[list[float]], strides: list[int]) -> list[np.ndarray]:
    """Share anchor shapes among prediction maps: smallest shapes to the finest stride.

    ``strides`` are the maps' strides (one per map, any order); the result follows that order.
    """
    shapes = np.asarray(anchors, dtype=np.float64).reshape(-1, 2)
    if len(shapes) < len(strides):
        raise ValueError(f"{len(shapes)} anchors cannot be shared by {len(strides)} maps")
    by_size = shapes[np.argsort(np.sqrt(shapes[:, 0] * shapes[:, 1]), kind="stable")]
    order = np.argsort(strides, kind="stable")
    groups = np.array_split(by_size, len(strides))
    result: list[np.ndarray] = [np.empty((0, 2))] * len(strides)
    for rank, index in enumerate(order):
        result[index] = groups[rank]
    return result


def densify_shapes(shapes: np.ndarray, stride: int, copies: int) -> tuple[np.ndarray, np.ndarray]:
    """FaceBoxes' anchor densification: ``(K, 2)`` shapes -> ``(K', 2)`` shapes, ``(K', 2)`` shifts.

    Why: on a stride-16 map a pedestrian 7-12 px wide lies up to 8 px off every anchor centre,
    and a 10-px anchor shifted 8 px overlaps it at IoU 0.1, so a thin box gets one positive
    anchor at best (a car 7.5). A shape narrower (lower) than the stride is repeated at
    ``copies`` positions across the cell in x (y), spaced ``stride / copies`` apart around the
    cell centre; wider shapes keep one copy at the centre. ``copies`` 1 changes nothing.
    """
    out_shapes, out_shifts = [], []
    for w, h in np.asarray(shapes, dtype=np.float64).reshape(-1, 2):
        nx = copies if w < stride else 1
        ny = copies if h < stride else 1
        xs = stride * ((np.arange(nx) + 0.5) / nx - 0.5)
        ys = stride * ((np.arange(ny) + 0.5) / ny - 0.5)
        for dy in ys:
            for dx in xs:
                out_shapes.append((w, h))
                out_shifts.append((dx, dy))
    return np.asarray(out_shapes).reshape(-1, 2), np.asarray(out_shifts).reshape(-1, 2)


class AnchorGrid(nn.Module):
    """Anchor boxes for every cell of every prediction map, in the head's output order.

    ``shapes[g]`` is a ``(K_g, 2)`` tensor of (w, h). With the map's ``strides[g]`` and
    ``offsets[g]`` (the backbone's receptive-field geometry), cell (i, j) has centre
    ``(offset + j·stride, offset + i·stride)``: the anchor sits where the cell's features look.
    Without them, a map of ``h×w`` cells on an ``H×W`` image is spread evenly,
    ``((j + 0.5)·W/w, (i + 0.5)·H/h)``. The boxes are ordered (row, column, anchor), matching
    the head's ``(N, K·D, h, w) -> (N, h·w·K, D)``. ``shifts[g]`` (``(K_g, 2)``, default 0)
    moves each shape's centre within the cell (``densify_shapes``).
    """

    def __init__(self, shapes: list[np.ndarray], strides: list[int] | None = None,
                 offsets: list[float] | None = None,
                 shifts: list[np.ndarray] | None = None) -> None:
        super().__init__()
        self.num_groups = len(shapes)
        if (strides is None) != (offsets is None) or (
                strides is not None and not len(strides) == len(offsets) == len(shapes)):
            raise ValueError("give a stride and an offset for every map, or neither")
        self.strides, self.offsets = strides, offsets
        for g, s in enumerate(shapes):
            self.register_buffer(f"shapes{g}", torch.as_tensor(s, dtype=torch.float32),
                                 persistent=False)
            shift = np.zeros((len(s), 2)) if shifts is None else shifts[g]
            self.register_buffer(f"shifts{g}", torch.as_tensor(shift, dtype=torch.float32)
                                 .reshape(-1, 2), persistent=False)

    def anchors_per_cell(self) -> list[int]:
        return [getattr(self, f"shapes{g}").shape[0] for g in range(self.num_groups)]

    def forward(self, feature_sizes: list[tuple[int, int]], image_size: tuple[int, int]) -> Tensor:
        """``[(h, w) per map], (H, W) -> (A, 4)`` boxes x1 y1 x2 y2 in input pixels."""
        image_h, image_w = image_size
        out = []
        for g, (h, w) in enumerate(feature_sizes):
            shapes = getattr(self, f"shapes{g}")
            device = shapes.device
            rows = torch.arange(h, device=device, dtype=torch.float32)
            cols = torch.arange(w, device=device, dtype=torch.float32)
            if self.strides is None:
                cy, cx = (rows + 0.5) * (image_h / h), (cols + 0.5) * (image_w / w)
            else:
                stride, offset = self.strides[g], self.offsets[g]
                cy, cx = offset + rows * stride, offset + cols * stride
            yy, xx = torch.meshgrid(cy, cx, indexing="ij")
            centres = torch.stack([xx, yy], dim=-1).reshape(h * w, 1, 2)  # (hw, 1, 2)
            centres = centres + getattr(self, f"shifts{g}").reshape(1, -1, 2)  # (hw, K, 2)
            half = shapes.reshape(1, -1, 2) / 2  # (1, K, 2)
            boxes = torch.cat([centres - half, centres + half], dim=-1)  # (hw, K, 4)
            out.append(boxes.reshape(-1, 4))
        return torch.cat(out)
