"""Anchor shapes by k-means, their sharing by scale, and the anchor grid's geometry/order."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from roadsight.detect.anchors import (
    AnchorGrid,
    anchors_kmeans,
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
