"""Fixtures of the drive tests: one torch thread, and a tiny bar-steering log."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Every drive test runs its tiny models on one torch thread."""


@pytest.fixture(scope="module")
def tiny_log(tmp_path_factory: pytest.TempPathFactory, write_bar_log) -> Path:
    """60 frames: a bright bar whose position is the steering label, on all three cameras."""
    return write_bar_log(tmp_path_factory.mktemp("tiny"), 60)
