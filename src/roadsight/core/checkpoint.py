"""One-file checkpoints: save atomically, load safely, rebuild the model from its config.

Format (DESIGN.md): ``{"format": "roadsight", "version": 1, "task", "config", "model",
"optimizer", "scheduler", "step", "rng", "metrics"}``. Loading uses
``torch.load(weights_only=True)`` so a checkpoint cannot run code; that is why RNG states are
stored as tensors and plain ints (see ``core.seeding``).
"""

from __future__ import annotations

import importlib
import io
import json
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import CheckpointError
from roadsight.core.foreign import describe_payload, describe_unloadable

FORMAT = "roadsight"
VERSION = 1

# Each task names the function that rebuilds its model from the saved config, as a string so
# that ``core`` does not import the capability packages that sit above it.
MODEL_BUILDERS = {
    "detect": "roadsight.detect.model:build_from_config",
    "video": "roadsight.video.model:build_from_config",
    "drive": "roadsight.drive.models:build_from_config",
}
# What each task's model is, in the words of an error message.
TASK_MODELS = {"detect": "detector", "video": "temporal detector", "drive": "steering model"}
# The metadata key under which an ONNX export carries its model config (``detect.export``);
# only detectors are exported, so a file with it is a detector.
ONNX_CONFIG_KEY = "roadsight_model_config"


def save_checkpoint(path: str | Path, *, task: str, config: dict[str, Any], model: Any,
                    optimizer: Any = None, scheduler: Any = None, step: int = 0,
                    metrics: dict[str, float] | None = None,
                    rng: dict[str, Any] | None = None,
                    extra: dict[str, Any] | None = None) -> None:
    """Write a checkpoint atomically (temp file, then rename: never half-written).

    ``extra``: further top-level entries (the trainer's weight average keeps the raw training
    weights there, ``"train_model"``, while ``"model"`` holds the averaged ones everyone loads).
    """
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
        **(extra or {}),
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


def _read(path: Path, mmap: bool = False) -> dict[str, Any]:
    """``torch.load(weights_only=True)`` of a roadsight checkpoint; anything else is refused
    with a line saying what the file is (``core.foreign``), never with torch's advice to
    load it unsafely."""
    import torch

    try:
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except Exception:
        # A refused pickle (UnpicklingError) or a corrupt file failing anywhere inside
        # torch's zip reader (RuntimeError, EOFError, KeyError, ...): say what the file is.
        raise CheckpointError(f"{path}: not a roadsight checkpoint: "
                              f"{describe_unloadable(path)}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a roadsight checkpoint: "
                              f"{describe_payload(payload)}")
    return payload


def load_checkpoint(path: str | Path, task: str | None = None) -> dict[str, Any]:
    """Load a checkpoint with ``weights_only=True``; refuse foreign, broken or unsafe files."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    damaged = _damaged_member(path)
    if damaged:
        raise CheckpointError(f"{path}: corrupt checkpoint (CRC mismatch in {damaged}: the "
                              f"file changed after it was written)")
    payload = _read(path)
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {payload.get('version')} is not "
                              f"supported (expected {VERSION})")
    if task is not None and payload.get("task") != task:
        raise CheckpointError(f"{path}: checkpoint is for task {payload.get('task')!r}, "
                              f"not {task!r}")
    return payload


def peek_checkpoint(path: str | Path) -> dict[str, Any]:
    """A roadsight checkpoint memory-mapped: its task, config and step cost no weight reads
    (no CRC check either: ``load_checkpoint`` does that when the weights are used)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    return _read(path, mmap=zipfile.is_zipfile(path))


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


def _onnx_task(path: Path) -> str:
    """The task of an ONNX file from its metadata (``detect.export`` writes it)."""
    try:
        import onnx
    except ImportError:
        raise CheckpointError(f"{path}: reading ONNX models needs the onnx package "
                              "(pip install onnx)") from None
    try:
        meta = {e.key: e.value for e in onnx.load(str(path), load_external_data=False)
                .metadata_props}
    except Exception:  # onnx raises protobuf's untyped DecodeError on a foreign file
        raise CheckpointError(f"{path}: not an ONNX model (cannot be parsed)") from None
    if ONNX_CONFIG_KEY not in meta:
        raise CheckpointError(f"{path}: an ONNX model not exported by roadsight (no "
                              f"{ONNX_CONFIG_KEY} in its metadata)")
    try:
        json.loads(meta[ONNX_CONFIG_KEY])
    except ValueError:
        raise CheckpointError(f"{path}: damaged ONNX metadata ({ONNX_CONFIG_KEY} is not "
                              "JSON)") from None
    return "detect"


def _named(task: str) -> str:
    return f"{task!r} ({TASK_MODELS.get(task, 'unknown task')})"


def require_task(path: str | Path, tasks: str | Sequence[str], onnx: bool = False) -> str:
    """Check, before any work, that ``path`` is a model of one of ``tasks``; return its task.

    Cheap: a checkpoint is memory-mapped and only its header fields are read; an ONNX file
    (accepted only with ``onnx=True``) is judged by its metadata. The refusal is one line
    naming the file, what it is and what the command needs.
    """
    path = Path(path)
    wanted = (tasks,) if isinstance(tasks, str) else tuple(tasks)
    needs = " or ".join(_named(t) for t in wanted)
    if not path.is_file():
        raise CheckpointError(f"{path}: model file not found")
    if path.suffix.lower() == ".onnx":
        if not onnx:
            raise CheckpointError(f"{path}: an ONNX export; this command needs a roadsight "
                                  f"checkpoint (.pt) of task {needs}")
        task = _onnx_task(path)
    else:
        task = peek_checkpoint(path).get("task")
    if task not in wanted:
        raise CheckpointError(f"{path}: a checkpoint of task {_named(str(task))}, but this "
                              f"command needs task {needs}")
    return task
