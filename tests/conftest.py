"""Shared fixtures: where the small real samples live, and how a missing one is handled.

The real samples sit in ``../shared/data`` beside the clone. A user's clone has none, so tests
that need them skip with a clear message — except under CI (``CI=true``), where a missing
sample is a broken machine and must fail instead of silently skipping.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"


def require(condition: bool, why: str) -> None:
    """Skip (or, under CI, fail) when a test's outside dependency is missing."""
    if condition:
        return
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"required under CI: {why}")
    pytest.skip(why)


@pytest.fixture(scope="session", name="require")
def require_fixture():
    """``require(condition, why)`` for test modules, which cannot import this file."""
    return require


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real KITTI / Udacity samples (``../shared/data``)."""
    require(SHARED_DATA.is_dir(), f"real samples not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def write_bar_log():
    """``write(folder, frames) -> driving_log.csv``: a simulator log with real JPEGs of a bright
    bar whose position is the steering label, on all three cameras (learnable in seconds)."""
    from datetime import datetime, timedelta

    import numpy as np
    from PIL import Image

    from roadsight.formats.udacity import DrivingLogRow, udacity_image_name, write_driving_log

    def write(folder: Path, frames: int) -> Path:
        (folder / "IMG").mkdir(parents=True, exist_ok=True)
        rng = np.random.default_rng(0)
        rows = []
        for i in range(frames):
            when = datetime(2021, 5, 1, 9, 0, 0) + timedelta(seconds=0.1 * i)
            steering = float(np.sin(i / 6))
            names = []
            for camera in ("center", "left", "right"):
                pixels = rng.integers(0, 40, (40, 80, 3), dtype=np.uint8)
                column = int(40 + 30 * steering)
                pixels[14:34, column - 3:column + 3] = 255
                name = udacity_image_name(camera, when)
                Image.fromarray(pixels).save(folder / "IMG" / name, quality=95)
                names.append(f"IMG/{name}")
            rows.append(DrivingLogRow(*names, steering, 0.3, 0.0, 15.0))
        write_driving_log(folder / "driving_log.csv", rows)
        return folder / "driving_log.csv"

    return write


@pytest.fixture()
def one_torch_thread():
    """One torch thread for tiny models: more only add overhead on the shared test cores."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
