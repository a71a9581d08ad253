"""Device selection that fails clearly instead of deep inside torch."""

from __future__ import annotations

from roadsight.core.errors import RoadsightError


def resolve_device(name: str = "auto"):
    """``auto`` -> cuda when available, else cpu; an unavailable device is a RoadsightError.
    Under torchrun, CUDA means this process's GPU, ``cuda:LOCAL_RANK``."""
    import torch

    from roadsight.core.distributed import local_device

    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    try:
        device = torch.device(name)
    except RuntimeError:
        raise RoadsightError(f"device {name!r}: expected cpu, cuda, cuda:N or auto") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise RoadsightError(f"device {name!r} requested but CUDA is not available here")
    return local_device(device)
