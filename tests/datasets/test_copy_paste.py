"""Copy-paste keeps KITTI's labels true: exact pasted boxes, occlusion of what it covers."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from roadsight.datasets.copy_paste import HORIZON, Crop, crop_bank, paste_objects, paste_one
from roadsight.datasets.detection import DetectionFrames
from roadsight.datasets.transforms import CopyPaste, DetectionSample
from roadsight.formats.kitti_object import ObjectLabels, write_image, write_labels

H, W = 100, 300


def crop(height: int = 20, width: int = 30, margin: int = 2) -> Crop:
    """A solid crop whose box sits ``margin`` px inside it, from a frame of height ``H``,
    its bottom 30 % of the height below the horizon."""
    h, w = height + 2 * margin, width + 2 * margin
    alpha = torch.zeros(h, w)
    alpha[margin:margin + height, margin:margin + width] = 1.0
    return Crop(image=torch.ones(3, h, w), alpha=alpha,
                box=(margin, margin, margin + width, margin + height), label=1, truncated=0.0,
                bottom=0.3, source_height=H)


def frame(boxes=(), occluded=(), ignore=()) -> DetectionSample:
    return DetectionSample(image=torch.zeros(3, H, W),
                           boxes=torch.tensor(boxes, dtype=torch.float32).reshape(-1, 4),
                           labels=torch.ones(len(boxes), dtype=torch.int64),
                           truncated=torch.zeros(len(boxes)),
                           occluded=torch.tensor(occluded, dtype=torch.int64).reshape(-1),
                           ignore=torch.tensor(ignore, dtype=torch.float32).reshape(-1, 4))


def test_pasted_box_is_exact_and_its_pixels_are_there() -> None:
    out = paste_one(frame(), crop(), scale=1.0, x=0.5, flip=False)
    assert out is not None and len(out.boxes) == 1
    bottom = H * (HORIZON + 0.3)
    left = round(0.5 * (W - 34))
    top = round(bottom - 22)
    expected = torch.tensor([left + 2, top + 2, left + 32, top + 22], dtype=torch.float32)
    torch.testing.assert_close(out.boxes[0], expected)
    x1, y1, x2, y2 = expected.int().tolist()
    assert (out.image[:, y1:y2, x1:x2] == 1).all()  # the object's pixels fill its box
    assert out.image[:, :, :x1 - 1].max() == 0 and out.image[:, :, x2 + 1:].max() == 0


def test_scale_moves_and_sizes_the_object_on_the_road_plane() -> None:
    near = paste_one(frame(), crop(), scale=1.4, x=0.0, flip=False).boxes[0]
    far = paste_one(frame(), crop(), scale=0.7, x=0.0, flip=False).boxes[0]
    for box, scale in ((near, 1.4), (far, 0.7)):
        assert float(box[3] - box[1]) == pytest.approx(20 * scale, abs=1.0)
        assert float(box[3]) == pytest.approx(H * (HORIZON + 0.3 * scale), abs=1.0)


def test_objects_behind_it_change_occlusion_level() -> None:
    pasted = paste_one(frame(), crop(), scale=1.0, x=0.5, flip=False).boxes[0].tolist()
    x1, y1, x2, y2 = pasted
    width = x2 - x1
    partly = [x2 - 0.2 * width, y1 + 1, x2 + 0.8 * width, y2 - 2]  # 20 % covered, behind
    largely = [x1 - 0.4 * width, y1 + 1, x1 + 0.6 * width, y2 - 2]  # 60 % covered, behind
    hidden = [x1 + 2, y1 + 2, x1 + 10, y1 + 8]  # inside it, behind
    apart = [0, 40, 20, 60]  # not touched
    out = paste_one(frame([partly, largely, hidden, apart], [0, 0, 0, 1]), crop(), 1.0, 0.5,
                    False)
    assert out is not None
    assert out.occluded.tolist() == [1, 2, 1, 0]  # partly, largely, untouched (kept 1), new
    assert out.boxes.tolist()[:3] == [partly, largely, apart]
    assert hidden in out.ignore.tolist()  # almost entirely covered: an ignore region now


def test_never_behind_an_object_nor_over_dontcare() -> None:
    pasted = paste_one(frame(), crop(), scale=1.0, x=0.5, flip=False).boxes[0].tolist()
    x1, y1, x2, y2 = pasted
    in_front = [x1 - 5, y1, x2 - 10, y2 + 5]  # its bottom is lower: it is nearer
    assert paste_one(frame([in_front], [0]), crop(), 1.0, 0.5, False) is None
    dontcare = [x1 + 5, y1 - 10, x1 + 15, y1 + 5]
    assert paste_one(frame(ignore=[dontcare]), crop(), 1.0, 0.5, False) is None


def test_flip_mirrors_the_box_inside_an_asymmetric_crop() -> None:
    c = crop()
    c = Crop(image=c.image, alpha=c.alpha, box=(2, 2, 26, 22), label=1, truncated=0.0,
             bottom=0.3, source_height=H)
    plain = paste_one(frame(), c, 1.0, 0.0, False).boxes[0]
    mirrored = paste_one(frame(), c, 1.0, 0.0, True).boxes[0]
    assert float(plain[0]) == 2 and float(mirrored[0]) == 34 - 26


def test_bank_takes_clean_objects_and_paste_is_seeded(tmp_path) -> None:
    root = tmp_path / "k"
    rgb = np.full((H, W, 3), 90, np.uint8)
    rows = [("Car", 0.0, 0, -10, 100, 40, 160, 75, -1, -1, -1, -1000, -1000, -1000, -10),
            ("Car", 0.0, 2, -10, 10, 40, 60, 75, -1, -1, -1, -1000, -1000, -1000, -10),
            ("Car", 0.0, 0, -10, 200, 50, 220, 60, -1, -1, -1, -1000, -1000, -1000, -10)]
    write_image(root / "training" / "image_2" / "000000.png", rgb)
    write_labels(root / "training" / "label_2" / "000000.txt", ObjectLabels.from_rows(rows))
    frames = DetectionFrames(root, ["Car"], [W, H], split="all")
    config = CopyPaste(prob=1.0, min_height=20)
    bank = crop_bank([frames], config)
    assert len(bank) == 1  # the occluded one and the 10 px one are not clean crops
    assert bank[0].box[3] - bank[0].box[1] == 35
    one = paste_objects(frame(), bank, np.random.default_rng(3), config)
    two = paste_objects(frame(), bank, np.random.default_rng(3), config)
    assert len(one.boxes) >= 1 and torch.equal(one.image, two.image)
    assert torch.equal(one.boxes, two.boxes)
