"""Say what a ``.pt`` file is when it is not a roadsight checkpoint, without running it.

Why: torch's own refusal of a pickled object advises ``weights_only=False``, which would run
whatever code the file names. A user who passed a plain ``state_dict``, a whole model saved
with ``torch.save(model)`` or a file of another kind needs to hear what the file *is*; the
pickle is only read as opcodes (``pickletools``), never executed.
"""

from __future__ import annotations

import pickletools
import zipfile
from pathlib import Path
from typing import Any

# Globals a plain torch.save file names (tensor rebuilding, storages, dtypes, OrderedDict);
# any other global is code that unpickling would import and run.
_PLAIN = {"collections.OrderedDict", "builtins.set", "__builtin__.set"}


def _plain(name: str) -> bool:
    return (name in _PLAIN or name.startswith("torch._utils.")
            or (name.startswith("torch.") and name.count(".") == 1))


def describe_payload(payload: Any) -> str:
    """What a file that torch loaded safely holds, e.g. 'a state_dict of 52 tensors'."""
    import torch

    if isinstance(payload, torch.Tensor):
        return f"a plain PyTorch file holding one tensor of shape {tuple(payload.shape)}"
    if isinstance(payload, dict):
        if payload and all(isinstance(v, torch.Tensor) for v in payload.values()):
            first = next(iter(payload))
            return (f"a plain PyTorch file holding a state_dict of {len(payload)} tensors "
                    f"(first {first!r}), with no task or config to rebuild a model from")
        keys = ", ".join(repr(k) for k in list(payload)[:6])
        more = ", ..." if len(payload) > 6 else ""
        return f"a plain PyTorch file holding a dict with keys {keys}{more}"
    return f"a plain PyTorch file holding a {type(payload).__name__}"


def _pickle_globals(data: bytes) -> list[str]:
    """``module.name`` of every global a pickle would import, in order, read as opcodes."""
    names, strings = [], []
    try:
        for opcode, arg, _ in pickletools.genops(data):
            if opcode.name == "GLOBAL":
                names.append(".".join(str(arg).split(" ", 1)))
            elif opcode.name == "STACK_GLOBAL" and len(strings) >= 2:
                names.append(f"{strings[-2]}.{strings[-1]}")
            elif isinstance(arg, str):
                strings.append(arg)
    except Exception:  # a damaged pickle: report the globals seen so far
        pass
    return names


def _pickle_bytes(path: Path) -> bytes | None:
    """The pickle inside a torch zip file (``*/data.pkl``) or the file itself if it is one."""
    if zipfile.is_zipfile(path):
        try:
            with zipfile.ZipFile(path) as archive:
                member = next((n for n in archive.namelist() if n.endswith("data.pkl")), None)
                return archive.read(member) if member else None
        except (zipfile.BadZipFile, OSError, KeyError):
            return None
    head = path.read_bytes()
    return head if head[:1] == b"\x80" else None  # pickle protocol 2+ starts with PROTO


def describe_unloadable(path: Path) -> str:
    """What a file is that ``torch.load(weights_only=True)`` refused or could not read."""
    if zipfile.is_zipfile(path) and _pickle_bytes(path) is None:
        return "a zip archive, not a PyTorch file"
    data = _pickle_bytes(path)
    if data is None:
        if path.suffix.lower() == ".onnx":
            return "an ONNX model, not a PyTorch checkpoint"
        head = path.read_bytes()[:4096]
        if head.startswith(b"PK\x03\x04"):  # torch's zip format, its directory lost
            return "a PyTorch file that is truncated or corrupt (no readable zip directory)"
        try:
            head.decode("utf-8")
            return "a text file, not a PyTorch file"
        except UnicodeDecodeError:
            return "not a PyTorch file (neither torch's zip format nor a pickle)"
    code = list(dict.fromkeys(n for n in _pickle_globals(data) if not _plain(n)))
    if code:
        shown = ", ".join(code[:3]) + (", ..." if len(code) > 3 else "")
        return (f"a pickled Python object that needs code to load ({shown}), e.g. a whole "
                f"model saved with torch.save(model); refused, as loading it would run that "
                f"code (save model.state_dict() instead)")
    return "a PyTorch file that is truncated or corrupt"


def read_state_dict(path: str | Path, expected: str) -> dict[str, Any]:
    """A plain ``torch.save``'d state dict (``--weights PATH``), loaded with
    ``weights_only=True``; anything else is one line saying what the file is instead."""
    import torch

    from roadsight.core.errors import RoadsightError

    path = Path(path)
    if not path.is_file():
        raise RoadsightError(f"{path}: no such file (expected {expected})")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # refused pickle or corrupt file: say what it is
        raise RoadsightError(f"{path}: not {expected}: {describe_unloadable(path)}") from None
    if isinstance(state, dict) and state.get("format") == "roadsight":
        raise RoadsightError(f"{path}: not {expected}: a roadsight {state.get('task')!r} "
                             "checkpoint (weights of a whole model, with its config)")
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor)
                                              for v in state.values()):
        raise RoadsightError(f"{path}: not {expected}: {describe_payload(state)}")
    return state
