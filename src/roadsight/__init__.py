"""roadsight: camera perception for autonomous driving (detection, tracking, control)."""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__", "load"]


def load(path):
    """Rebuild a ready model from a roadsight checkpoint (see ``core.checkpoint.load_model``)."""
    from roadsight.core.checkpoint import load_model

    return load_model(path)
