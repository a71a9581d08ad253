"""Fixtures of the drive tests: one torch thread, and a tiny bar-steering log."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny models: threads only add overhead, and the test machine's cores are shared."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def tiny_log(tmp_path_factory: pytest.TempPathFactory, write_bar_log) -> Path:
    """60 frames: a bright bar whose position is the steering label, on all three cameras."""
    return write_bar_log(tmp_path_factory.mktemp("tiny"), 60)
