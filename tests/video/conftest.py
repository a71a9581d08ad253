"""Fixtures for the temporal-detector tests: a tiny tracking world and an untrained detector.

The world: two sequences of red "cars" sliding across a grey road, written with the real
KITTI tracking writers (``image_02/SSSS/NNNNNN.png``, ``label_02/SSSS.txt``, seqmaps), so the
clip loader and the streaming evaluation read the same files a user would give them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from roadsight.core.checkpoint import save_checkpoint
from roadsight.core.config import config_to_dict
from roadsight.detect.config import BackboneConfig, DetectConfig, ModelConfig
from roadsight.detect.model import build_detector
from roadsight.formats.kitti_object import write_image
from roadsight.formats.kitti_tracking import (
    SeqmapEntry,
    TrackingLabels,
    write_seqmap,
    write_tracking_labels,
)

FRAME_W, FRAME_H = 160, 80
N_FRAMES = 6


def _sequence(root: Path, seq: str, rng: np.random.Generator) -> None:
    rows = []
    starts = rng.uniform(0, 60, 2)
    for t in range(N_FRAMES):
        rgb = np.full((FRAME_H, FRAME_W, 3), 110, np.uint8)
        for track_id, x0 in enumerate(starts):
            x = int(x0 + 8 * t + 50 * track_id)
            y = 20 + 15 * track_id
            rgb[y:y + 30, x:x + 40] = (220, 30, 30)
            rows.append((t, track_id, x, y, x + 39, y + 29))
        write_image(root / "training/image_02" / seq / f"{t:06d}.png", rgb)
    n = len(rows)
    table = np.asarray(rows, np.float64)
    write_tracking_labels(root / "training/label_02" / f"{seq}.txt", TrackingLabels(
        frame=table[:, 0].astype(np.int64), track_id=table[:, 1].astype(np.int64),
        type=np.full(n, "Car", "<U14"), truncated=np.zeros(n, np.int64),
        occluded=np.zeros(n, np.int64), alpha=np.full(n, -10.0), bbox=table[:, 2:6],
        dimensions=np.full((n, 3), -1.0), location=np.full((n, 3), -1000.0),
        rotation_y=np.full(n, -10.0)))


@pytest.fixture(scope="session")
def tiny_tracking(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two 6-frame sequences; training_minus_val = 0000, val = 0001 (seqmaps beside label_02)."""
    root = tmp_path_factory.mktemp("tiny_tracking")
    rng = np.random.default_rng(0)
    for seq in ("0000", "0001"):
        _sequence(root, seq, rng)
    write_seqmap(root / "training/evaluate_tracking.seqmap.training_minus_val",
                 [SeqmapEntry("0000", 0, N_FRAMES)])
    write_seqmap(root / "training/evaluate_tracking.seqmap.val",
                 [SeqmapEntry("0001", 0, N_FRAMES)])
    return root


def _tiny_detect_config() -> DetectConfig:
    model = ModelConfig(backbone=BackboneConfig(name="squeezenet_v1", taps=["fire9"],
                                                weights=None),
                        classes=["Car", "Pedestrian"], input_size=[128, 64],
                        anchors=[[40.0, 30.0], [20.0, 15.0], [12.0, 30.0]])
    return DetectConfig(model=model)


@pytest.fixture(scope="session")
def tiny_detect_config() -> DetectConfig:
    """A SqueezeNet-1.1 detector at 128x64 input, two classes, three anchors, no weights."""
    return _tiny_detect_config()


@pytest.fixture(scope="session")
def tiny_detector_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained (seeded) detector saved as a ``detect`` checkpoint."""
    torch.manual_seed(0)
    config = _tiny_detect_config()
    model = build_detector(config.model, weights=None)
    path = tmp_path_factory.mktemp("detector") / "last.pt"
    save_checkpoint(path, task="detect", config=config_to_dict(config), model=model)
    return path
