"""KITTI object calibration files (``calib/NNNNNN.txt``): ``key: 12 numbers`` per line.

P0..P3 are the 3x4 projection matrices of the four cameras after rectification (P2 is the
left colour camera, ``image_2``), R0_rect the 3x3 rectifying rotation and Tr_velo_to_cam the
3x4 LiDAR-to-camera transform. Real files also carry Tr_imu_to_velo; it is kept when present
so that a file reads and writes back unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import FormatError
from roadsight.formats.text import DECIMAL, read_format_text

_SHAPES = {"P0": (3, 4), "P1": (3, 4), "P2": (3, 4), "P3": (3, 4), "R0_rect": (3, 3),
           "Tr_velo_to_cam": (3, 4), "Tr_imu_to_velo": (3, 4)}
_OPTIONAL = ("Tr_imu_to_velo",)


@dataclasses.dataclass(frozen=True, eq=False)
class Calib:
    """The matrices of one frame's calibration file, float64."""

    P0: np.ndarray  # (3, 4)
    P1: np.ndarray  # (3, 4)
    P2: np.ndarray  # (3, 4) left colour camera (image_2)
    P3: np.ndarray  # (3, 4)
    R0_rect: np.ndarray  # (3, 3)
    Tr_velo_to_cam: np.ndarray  # (3, 4)
    Tr_imu_to_velo: np.ndarray | None = None  # (3, 4), present in KITTI's own files

    def __eq__(self, other: object) -> bool:
        """Exact equality of every matrix (the round-trip guarantee)."""
        if not isinstance(other, Calib):
            return NotImplemented
        for field in dataclasses.fields(self):
            mine, theirs = getattr(self, field.name), getattr(other, field.name)
            if (mine is None) != (theirs is None):
                return False
            if mine is not None and not np.array_equal(mine, theirs):
                return False
        return True

    __hash__ = None  # type: ignore[assignment]  # mutable arrays inside


def read_calib(path: str | Path) -> Calib:
    """Read a calibration file; a missing, repeated or malformed key is a FormatError."""
    text = read_format_text(path)
    matrices: dict[str, np.ndarray] = {}
    for number, line in enumerate(text.split("\n"), start=1):
        if not line.strip(" \t\r"):
            continue
        key, colon, rest = line.partition(":")
        key = key.strip(" \t\r")
        if not colon or key not in _SHAPES:
            raise FormatError(path, number, f"expected 'KEY: numbers' with KEY one of "
                              f"{', '.join(_SHAPES)}, got {line.strip()[:40]!r}")
        if key in matrices:
            raise FormatError(path, number, f"{key} given twice")
        tokens = rest.split()
        shape = _SHAPES[key]
        if len(tokens) != shape[0] * shape[1]:
            raise FormatError(path, number, f"{key} needs {shape[0] * shape[1]} numbers, "
                              f"got {len(tokens)}")
        bad = [t for t in tokens if not DECIMAL.fullmatch(t) or not math.isfinite(float(t))]
        if bad:
            raise FormatError(path, number, f"{key}: not a number: {bad[0]!r}")
        matrices[key] = np.array([float(t) for t in tokens], dtype=np.float64).reshape(shape)
    missing = [key for key in _SHAPES if key not in matrices and key not in _OPTIONAL]
    if missing:
        raise FormatError(path, None, f"missing {', '.join(missing)}")
    return Calib(**matrices)


def write_calib(path: str | Path, calib: Calib) -> None:
    """Write a calibration file in KITTI's layout (numbers as ``%.12e`` where exact). Atomic."""
    lines = []
    for key, shape in _SHAPES.items():
        matrix = getattr(calib, key)
        if matrix is None:
            continue
        matrix = np.asarray(matrix, dtype=np.float64)
        if matrix.shape != shape or not np.isfinite(matrix).all():
            raise ValueError(f"{key} must be a finite {shape[0]}x{shape[1]} matrix")
        lines.append(f"{key}: " + " ".join(_fmt(x) for x in matrix.ravel().tolist()))
    atomic_write_text(path, "\n".join(lines) + "\n")


def _fmt(x: float) -> str:
    # KITTI writes 12 significant decimals; fall back to repr when they would lose bits.
    text = f"{x:.12e}"
    return text if float(text) == x else repr(x)
