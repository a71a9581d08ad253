"""Shared fixtures: where the small real samples live, and how a missing one is handled.

The real samples sit in ``../shared/data`` beside the clone. A user's clone has none, so tests
that need them skip with a clear message — except under CI (``CI=true``), where a missing
sample is a broken machine and must fail instead of silently skipping.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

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
