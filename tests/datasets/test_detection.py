"""Detection frames: KITTI semantics of targets, box-aware augmentation, step-pure batches."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from roadsight.datasets.detection import DetectionBatches, DetectionFrames, targets_from_labels
from roadsight.datasets.transforms import (
    AugmentConfig,
    DetectionSample,
    augment,
    horizontal_flip,
    resize_and_place,
)
from roadsight.formats.kitti_object import ObjectLabels, write_image, write_labels


def row(kind: str, box) -> tuple:
    return (kind, 0.0, 0, -10, *box, -1, -1, -1, -1000, -1000, -1000, -10)


def test_other_classes_and_dontcare_become_ignore_regions() -> None:
    labels = ObjectLabels.from_rows([row("Car", (0, 0, 10, 10)), row("Van", (20, 0, 30, 10)),
                                     row("DontCare", (40, 0, 50, 10)),
                                     row("Cyclist", (60, 0, 70, 10))])
    t = targets_from_labels(labels, ["Car", "Pedestrian", "Cyclist"])
    assert t["labels"].tolist() == [1, 3]
    assert t["boxes"][:, 0].tolist() == [0, 60]
    assert t["ignore"][:, 0].tolist() == [20, 40]


def square_sample() -> DetectionSample:
    """A 100×50 frame, white square at x 60..79, y 10..29, labelled exactly."""
    image = torch.zeros(3, 50, 100)
    image[:, 10:30, 60:80] = 1.0
    return DetectionSample(image=image, boxes=torch.tensor([[60.0, 10.0, 80.0, 30.0]]),
                           labels=torch.tensor([1]), truncated=torch.tensor([0.0]),
                           occluded=torch.tensor([0]), ignore=torch.zeros(0, 4))


def white_extent(image: torch.Tensor) -> list[float]:
    ys, xs = torch.nonzero(image[0] > 0.75, as_tuple=True)
    return [xs.min().item(), ys.min().item(), xs.max().item() + 1.0, ys.max().item() + 1.0]


def test_flip_moves_box_with_pixels() -> None:
    flipped = horizontal_flip(square_sample())
    assert flipped.boxes[0].tolist() == [20.0, 10.0, 40.0, 30.0]
    assert white_extent(flipped.image) == flipped.boxes[0].tolist()


@pytest.mark.parametrize("scale,offset", [(1.0, (0, 0)), (2.0, (-40, -10)), (0.5, (7, 3))])
def test_scale_and_translate_keep_box_on_the_object(scale, offset) -> None:
    out = resize_and_place(square_sample(), (50, 100), scale, offset)
    np.testing.assert_allclose(white_extent(out.image), out.boxes[0].tolist(), atol=1.0)


def test_box_mostly_cut_away_becomes_ignore_region_and_truncation_follows() -> None:
    sample = square_sample()
    half_out = resize_and_place(sample, (50, 100), 1.0, (30, 0))  # square now at x 90..110
    assert len(half_out.boxes) == 1 and half_out.truncated[0].item() == pytest.approx(0.5)
    gone = resize_and_place(sample, (50, 100), 1.0, (35, 0))  # only 5 of 20 px left
    assert len(gone.boxes) == 0 and gone.ignore.tolist() == [[95.0, 10.0, 100.0, 30.0]]


def test_augmentation_is_a_function_of_its_generator() -> None:
    config = AugmentConfig()
    a = augment(square_sample(), (50, 100), np.random.default_rng(5), config)
    b = augment(square_sample(), (50, 100), np.random.default_rng(5), config)
    assert torch.equal(a.image, b.image) and torch.equal(a.boxes, b.boxes)


@pytest.fixture
def small_root(tmp_path):
    for i in range(5):
        rgb = np.full((40, 80, 3), i * 40, dtype=np.uint8)
        write_image(tmp_path / "training" / "image_2" / f"{i:06d}.png", rgb)
        write_labels(tmp_path / "training" / "label_2" / f"{i:06d}.txt",
                     ObjectLabels.from_rows([row("Car", (10, 10, 30, 30))]))
    return tmp_path


def test_frames_resize_to_network_input_and_scale_boxes(small_root) -> None:
    frames = DetectionFrames(small_root, ["Car"], [160, 20], split="all")
    sample = frames.sample(0)
    assert sample.image.shape == (3, 20, 160)
    assert sample.boxes[0].tolist() == [20.0, 5.0, 60.0, 15.0]


def test_batch_of_a_step_is_pure_and_epochs_cover_every_frame(small_root) -> None:
    frames = DetectionFrames(small_root, ["Car"], [80, 40], split="all")
    batches = DetectionBatches(frames, 2, seed=3, augment_config=AugmentConfig())
    later = batches(7)
    batches(1)
    again = batches(7)
    assert torch.equal(later[0], again[0])
    seen = [i for step in range(1, 6) for i in batches.indices(step)]  # 10 = two epochs
    assert sorted(seen[:5]) == list(range(5)) and sorted(seen[5:]) == list(range(5))
