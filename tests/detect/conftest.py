"""Fixtures for the detector tests: a tiny KITTI object root drawn on the fly.

Each frame is a grey road with a few solid-coloured boxes: red "cars", blue "pedestrians" and
one hatched DontCare region, written with the real KITTI writers, so the detector tests
exercise the same files a user would give it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from roadsight.formats.kitti_object import ObjectLabels, write_image, write_labels, write_split

FRAME_W, FRAME_H = 192, 96


def _row(kind: str, box: tuple[float, float, float, float]) -> tuple:
    return (kind, 0.0, 0, -10, *box, -1, -1, -1, -1000, -1000, -1000, -10)


def make_kitti_root(root: Path, n_frames: int, seed: int = 0) -> Path:
    """Write ``n_frames`` synthetic frames into ``root/training`` with train/val splits."""
    rng = np.random.default_rng(seed)
    ids = [f"{i:06d}" for i in range(n_frames)]
    for fid in ids:
        rgb = np.full((FRAME_H, FRAME_W, 3), 110, dtype=np.uint8)
        rgb += rng.integers(0, 12, size=rgb.shape, dtype=np.uint8)
        rows = []
        for _ in range(int(rng.integers(1, 3))):
            w, h = int(rng.integers(40, 64)), int(rng.integers(30, 44))
            x, y = int(rng.integers(0, FRAME_W - w)), int(rng.integers(24, FRAME_H - h))
            if any(not (x + w < r[4] or x > r[6] or y + h < r[5] or y > r[7]) for r in rows):
                continue
            rgb[y:y + h, x:x + w] = (220, 30, 30)
            rows.append(_row("Car", (x, y, x + w - 1, y + h - 1)))
        if rng.random() < 0.5:
            x, y = int(rng.integers(0, FRAME_W - 12)), int(rng.integers(0, 20))
            rgb[y:y + 10, x:x + 12:2] = 40
            rows.append(_row("DontCare", (x, y, x + 11, y + 9)))
        write_image(root / "training" / "image_2" / f"{fid}.png", rgb)
        write_labels(root / "training" / "label_2" / f"{fid}.txt", ObjectLabels.from_rows(rows))
    write_split(root / "ImageSets" / "train.txt", ids)
    write_split(root / "ImageSets" / "val.txt", ids)
    return root


@pytest.fixture(scope="session")
def tiny_kitti(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six frames of red cars (train = val, so a few steps can overfit them)."""
    return make_kitti_root(tmp_path_factory.mktemp("tiny_kitti"), 6)


@pytest.fixture
def kitti_root_factory():
    """``make(root, n_frames, seed)``: more tiny roots, for tests that train on several."""
    return make_kitti_root


@pytest.fixture(autouse=True)
def one_torch_thread():
    """One intra-op thread: on a shared 2-core machine, torch's thread pool fighting other
    processes makes these small convolutions ten times slower."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _tiny_model_config(**changes):
    """A SqueezeNet V1 cut at fire5 (stride 8) on a 96×48 input: small enough to train here."""
    from roadsight.core.config import apply_overrides
    from roadsight.detect.config import ModelConfig

    config = apply_overrides(ModelConfig(), [
        "backbone.name=squeezenet_v1", "backbone.taps=[fire5]", "backbone.weights=null",
        "backbone.batch_norm=true", "input_size=[96,48]", "classes=[Car]",
        "anchors=[[15,12],[25,18],[35,25]]"])
    for key, value in changes.items():
        config = apply_overrides(config, [f"{key}={value}"])
    return config


@pytest.fixture
def tiny_config():
    """Factory of tiny model configs; keyword arguments are overrides (``key=value``)."""
    return _tiny_model_config
