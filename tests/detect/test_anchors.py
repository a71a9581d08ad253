"""Anchor shapes by k-means, their sharing by scale, and the anchor grid's geometry/order."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import Tensor
from torchvision.ops import box_iou

from roadsight.detect.anchors import (
    AnchorGrid,
    anchors_kmeans,
    densify_shapes,
    iou_wh,
    mean_best_iou,
    split_anchors_by_scale,
)

PLANTED = np.array([[20.0, 20.0], [60.0, 30.0], [30.0, 80.0], [150.0, 90.0]])


def planted_boxes(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([c * rng.uniform(0.95, 1.05, size=(200, 2)) for c in PLANTED])


@pytest.mark.parametrize("metric", ["iou", "euclidean"])
def test_kmeans_recovers_planted_clusters(metric: str) -> None:
    found = anchors_kmeans(planted_boxes(), 4, metric)
    expected = PLANTED[np.argsort(PLANTED.prod(axis=1))]
    np.testing.assert_allclose(found, expected, rtol=0.03)


def test_kmeans_anchors_cover_the_data_better_than_one_shape() -> None:
    boxes = planted_boxes(1)
    assert mean_best_iou(boxes, anchors_kmeans(boxes, 4)) > 0.9
    assert mean_best_iou(boxes, anchors_kmeans(boxes, 1)) < 0.5


def test_iou_distance_treats_small_boxes_fairly() -> None:
    # Same 10 px difference: negligible for a big box, large for a small one.
    assert iou_wh(np.array([[10.0, 10.0]]), np.array([[20.0, 20.0]]))[0, 0] == pytest.approx(0.25)
    assert iou_wh(np.array([[200.0, 200.0]]), np.array([[210.0, 210.0]]))[0, 0] > 0.9


def test_smallest_anchors_go_to_the_finest_stride() -> None:
    anchors = [[100, 100], [10, 10], [50, 50], [20, 20], [200, 200]]
    coarse, fine = split_anchors_by_scale(anchors, [16, 8])
    assert fine.tolist() == [[10, 10], [20, 20], [50, 50]]
    assert coarse.tolist() == [[100, 100], [200, 200]]


def test_grid_centres_cells_and_orders_row_column_anchor() -> None:
    grid = AnchorGrid([np.array([[10.0, 20.0], [30.0, 30.0]])])
    boxes = grid([(2, 3)], (32, 48))  # 2×3 cells of 16 px
    assert boxes.shape == (2 * 3 * 2, 4)
    # index = (row * 3 + col) * K + k: row 1, col 2, anchor 0 has centre (40, 24).
    torch.testing.assert_close(boxes[(1 * 3 + 2) * 2 + 0], torch.tensor([35.0, 14.0, 45.0, 34.0]))
    torch.testing.assert_close(boxes[1], torch.tensor([-7.0, -7.0, 23.0, 23.0]))


def test_grid_with_strides_places_cells_at_offset_plus_stride() -> None:
    grid = AnchorGrid([np.array([[10.0, 10.0]])], strides=[16], offsets=[14.5])
    boxes = grid([(2, 3)], (32, 48))
    centres = (boxes[:, :2] + boxes[:, 2:]) / 2
    torch.testing.assert_close(centres[0], torch.tensor([14.5, 14.5]))
    torch.testing.assert_close(centres[1 * 3 + 2], torch.tensor([46.5, 30.5]))


def test_densify_repeats_only_shapes_thinner_than_the_stride() -> None:
    shapes, shifts = densify_shapes(np.array([[8.0, 24.0], [40.0, 30.0]]), 16, 4)
    assert shapes.tolist() == [[8.0, 24.0]] * 4 + [[40.0, 30.0]]
    assert shifts.tolist() == [[-6.0, 0.0], [-2.0, 0.0], [2.0, 0.0], [6.0, 0.0], [0.0, 0.0]]
    same, none = densify_shapes(np.array([[8.0, 24.0]]), 16, 1)
    assert same.tolist() == [[8.0, 24.0]] and none.tolist() == [[0.0, 0.0]]


def test_densified_grid_gives_a_thin_box_between_centres_an_overlapping_anchor() -> None:
    # A 10x30 pedestrian centred 6 px right of a cell centre, on a stride-16 grid.
    box = torch.tensor([[14.5 + 6 - 5, 15.5, 14.5 + 6 + 5, 45.5]])
    shape = np.array([[10.0, 30.0]])
    plain = AnchorGrid([shape], strides=[16], offsets=[14.5])([(3, 3)], (48, 48))
    shapes, shifts = densify_shapes(shape, 16, 4)
    dense = AnchorGrid([shapes], strides=[16], offsets=[14.5], shifts=[shifts])([(3, 3)],
                                                                               (48, 48))
    assert dense.shape[0] == 4 * plain.shape[0]
    assert box_iou(box, plain).max() < 0.3  # best: 4 of its 10 px wide overlap (6 px off)
    assert box_iou(box, dense).max() == pytest.approx(1.0)  # a copy sits at +6 px


def _receptive_centres(backbone, tap: str, length: int, axis: int, size: tuple[int, int]
                       ) -> dict[int, float]:
    """Centre (input pixels) of each cell's receptive field along ``axis`` (3: x, 2: y), found
    by lighting one pixel line at a time in a net of positive weights: a cell responds iff
    the line is inside its receptive field (max-pool and ReLU keep any positive input)."""
    images = torch.zeros(length, 3, *size)
    for i in range(length):
        images.select(axis, i)[i] = 1.0
    with torch.no_grad():
        response = backbone(images)[tap].sum(dim=1).amax(dim=4 - axis) > 0  # (length, cells)
    centres = {}
    for cell in range(response.shape[1]):
        lit = torch.nonzero(response[:, cell])[:, 0]
        if len(lit) and lit[0] > 0 and lit[-1] < length - 1:  # field inside the image
            centres[cell] = (float(lit[0]) + float(lit[-1]) + 1) / 2
    return centres


def _anchor_centres(detector, tap: str, size: tuple[int, int], axis: int) -> Tensor:
    """Anchor centres along x (``axis`` 0) or y (1) of a map's first row / column."""
    h, w = detector.backbone(torch.zeros(1, 3, *size))[tap].shape[-2:]
    anchors = detector.anchors([(h, w)], size)
    centres = ((anchors[:, axis] + anchors[:, axis + 2]) / 2).view(h, w)
    return centres[0] if axis == 0 else centres[:, 0]


@pytest.mark.parametrize(("name", "tap"), [("squeezenet_v1", "fire6"),
                                           ("squeezenet_v2", "fire5")])
def test_anchor_centres_sit_on_their_cells_receptive_field(name: str, tap: str) -> None:
    # Regression: anchors were spread evenly ((j + 0.5)·stride) while SqueezeNet's unpadded
    # max-pools put cell j's field at 14.5 + 16·j: every anchor was 6.5 px off its features,
    # most of a pedestrian anchor's width at 624×192.
    from roadsight.detect.config import BackboneConfig, ModelConfig
    from roadsight.detect.model import build_detector

    config = ModelConfig(backbone=BackboneConfig(name=name, taps=[tap], weights=None),
                         input_size=[160, 160], anchors=[[10.0, 10.0]])
    detector = build_detector(config).eval()
    with torch.no_grad():
        for module in detector.backbone.modules():
            if isinstance(module, torch.nn.Conv2d):
                module.weight.fill_(1.0 / module.weight[0].numel())
                module.bias.zero_()
    # Thin images (one cell across the other axis) keep the probe batches cheap.
    centre_x = _anchor_centres(detector, tap, (16, 160), 0)
    centre_y = _anchor_centres(detector, tap, (160, 16), 1)
    found_x = _receptive_centres(detector.backbone, tap, 160, 3, (16, 160))
    found_y = _receptive_centres(detector.backbone, tap, 160, 2, (160, 16))
    assert found_x and found_y
    for cell, centre in found_x.items():
        assert float(centre_x[cell]) == pytest.approx(centre, abs=0.01), cell
    for cell, centre in found_y.items():
        assert float(centre_y[cell]) == pytest.approx(centre, abs=0.01), cell


def test_kmeans_restarts_keep_the_start_with_the_lowest_mean_distance() -> None:
    # Twelve loose clusters for five centroids: single starts end in different optima.
    rng = np.random.default_rng(3)
    centres = rng.uniform(5, 150, size=(12, 2))
    boxes = np.concatenate([c * rng.uniform(0.8, 1.25, size=(40, 2)) for c in centres])
    singles = [anchors_kmeans(boxes, 5, seed=s, restarts=1) for s in range(6)]
    covers = [mean_best_iou(boxes, a) for a in singles]
    assert max(covers) - min(covers) > 0.01  # the starts do disagree, so the choice matters
    best = anchors_kmeans(boxes, 5, seed=0, restarts=6)
    np.testing.assert_allclose(best, singles[int(np.argmax(covers))])
    # Euclidean: the kept run is the one with the lowest mean squared distance.
    singles = [anchors_kmeans(boxes, 5, "euclidean", seed=s, restarts=1) for s in range(6)]
    sse = [(np.linalg.norm(boxes[:, None] - a[None], axis=2).min(axis=1) ** 2).mean()
           for a in singles]
    np.testing.assert_allclose(anchors_kmeans(boxes, 5, "euclidean", seed=0, restarts=6),
                               singles[int(np.argmin(sse))])
    with pytest.raises(ValueError, match="restarts"):
        anchors_kmeans(boxes, 5, restarts=0)


def test_kmeans_skips_boxes_without_area_whatever_the_seed() -> None:
    # A third of the labels clipped to lines: seeded on one of them, k-means++ drew from NaN.
    boxes = planted_boxes()
    flat = np.column_stack([boxes[: len(boxes) // 2, 0], np.zeros(len(boxes) // 2)])
    with_lines = np.vstack([boxes, flat, flat[:, ::-1]])
    for seed in range(20):
        found = anchors_kmeans(with_lines, 4, "iou", seed=seed)
        assert np.isfinite(found).all() and (found > 0).all()
    np.testing.assert_allclose(anchors_kmeans(with_lines, 4, "iou", seed=0),
                               anchors_kmeans(boxes, 4, "iou", seed=0))
