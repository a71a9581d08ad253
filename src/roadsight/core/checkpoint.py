"""One-file checkpoints: save atomically, load safely, rebuild the model from its config.

Format (DESIGN.md): ``{"format": "roadsight", "version": 1, "task", "config", "model",
"optimizer", "scheduler", "step", "rng", "metrics"}``. Loading uses
``torch.load(weights_only=True)`` so a checkpoint cannot run code; that is why RNG states are
stored as tensors and plain ints (see ``core.seeding``).
"""

from __future__ import annotations

import importlib
import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import CheckpointError

FORMAT = "roadsight"
VERSION = 1

# Each task names the function that rebuilds its model from the saved config, as a string so
# that ``core`` does not import the capability packages that sit above it.
MODEL_BUILDERS = {
    "detect": "roadsight.detect.model:build_from_config",
    "video": "roadsight.video.model:build_from_config",
    "drive": "roadsight.drive.models:build_from_config",
}


def save_checkpoint(path: str | Path, *, task: str, config: dict[str, Any], model: Any,
                    optimizer: Any = None, scheduler: Any = None, step: int = 0,
                    metrics: dict[str, float] | None = None,
                    rng: dict[str, Any] | None = None) -> None:
    """Write a checkpoint atomically (temp file, then rename: never half-written)."""
    import torch

    from roadsight.core.seeding import capture_rng_state

    payload = {
        "format": FORMAT,
        "version": VERSION,
        "task": task,
        "config": config,
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "scheduler": scheduler.state_dict() if scheduler is not None else None,
        "step": int(step),
        "rng": rng if rng is not None else capture_rng_state(),
        "metrics": dict(metrics or {}),
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def _damaged_member(path: Path) -> str | None:
    """The first member of a zip checkpoint whose CRC-32 does not match, or None.

    torch.save writes a zip with a CRC per record but torch.load never checks them, so a
    flipped bit inside a weight tensor would load silently as a different model.
    """
    if not zipfile.is_zipfile(path):
        return None  # not torch's zip format: torch.load gives the precise refusal
    try:
        with zipfile.ZipFile(path) as archive:
            return archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError):
        return "the zip directory"


def load_checkpoint(path: str | Path, task: str | None = None) -> dict[str, Any]:
    """Load a checkpoint with ``weights_only=True``; refuse foreign, broken or unsafe files."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    damaged = _damaged_member(path)
    if damaged:
        raise CheckpointError(f"{path}: corrupt checkpoint (CRC mismatch in {damaged}: the "
                              f"file changed after it was written)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as problem:
        first = str(problem).strip().splitlines()[0] if str(problem).strip() else "unsafe"
        raise CheckpointError(f"{path}: refused to load (not a plain-weights checkpoint: "
                              f"{first})") from None
    except Exception as problem:
        # A corrupt file can fail anywhere inside torch's zip reader or its weights-only
        # unpickler (RuntimeError, EOFError, KeyError, IndexError, TypeError, ...): all of
        # them mean the same thing to the user.
        raise CheckpointError(f"{path}: not a readable checkpoint (truncated or corrupt: "
                              f"{type(problem).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a roadsight checkpoint")
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {payload.get('version')} is not "
                              f"supported (expected {VERSION})")
    if task is not None and payload.get("task") != task:
        raise CheckpointError(f"{path}: checkpoint is for task {payload.get('task')!r}, "
                              f"not {task!r}")
    return payload


def load_model(path: str | Path, task: str | None = None) -> Any:
    """Rebuild the model saved in ``path`` from its config and load its weights (eval mode)."""
    payload = load_checkpoint(path, task)
    builder_name = MODEL_BUILDERS.get(payload["task"])
    if builder_name is None:
        raise CheckpointError(f"{path}: no model builder for task {payload['task']!r}")
    module_name, attr = builder_name.split(":")
    build = getattr(importlib.import_module(module_name), attr)
    model = build(payload["config"])
    try:
        model.load_state_dict(payload["model"])
    except RuntimeError as problem:
        raise CheckpointError(f"{path}: weights do not fit the model built from its config "
                              f"({str(problem).splitlines()[0]})") from None
    return model.eval()
