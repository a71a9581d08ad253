"""The KITTI object folder layout and split files.

A KITTI root holds ``training/{image_2,label_2,calib}`` (and ``ImageSets/{train,val}.txt``
for a split); users also point at the ``training`` folder itself, so both are accepted.
A split file lists one frame id per line, like the widely used ``ImageSets/val.txt``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import FormatError, RoadsightError
from roadsight.formats.text import read_format_text


class KittiObjectRoot:
    """Paths of a KITTI object data set given ``DIR`` (with ``training/``) or ``DIR/training``."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise RoadsightError(f"{self.root}: no such folder")
        nested = self.root / "training"
        self.base = nested if nested.is_dir() else self.root

    @property
    def image_dir(self) -> Path:
        return self.base / "image_2"

    @property
    def label_dir(self) -> Path:
        return self.base / "label_2"

    @property
    def calib_dir(self) -> Path:
        return self.base / "calib"

    def frame_ids(self) -> list[str]:
        """Sorted ids of the frames, i.e. of the images in ``image_2``."""
        if not self.image_dir.is_dir():
            raise RoadsightError(f"{self.root}: no image_2 folder (expected DIR/training/image_2 "
                                 "or DIR/image_2)")
        return sorted(p.stem for p in self.image_dir.glob("*.png"))

    def image_path(self, frame_id: str) -> Path:
        return self.image_dir / f"{frame_id}.png"

    def label_path(self, frame_id: str) -> Path:
        return self.label_dir / f"{frame_id}.txt"

    def calib_path(self, frame_id: str) -> Path:
        return self.calib_dir / f"{frame_id}.txt"

    def split_path(self, name: str) -> Path:
        """``DIR/ImageSets/<name>.txt`` (``DIR`` as given to the constructor)."""
        return self.root / "ImageSets" / f"{name}.txt"


def read_split(path: str | Path) -> list[str]:
    """Frame ids in file order; blank lines skipped, a repeated id or a line with spaces is
    a FormatError."""
    text = read_format_text(path)
    ids: list[str] = []
    first_line: dict[str, int] = {}
    for number, line in enumerate(text.split("\n"), start=1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != 1:
            raise FormatError(path, number, f"expected one frame id, got {len(tokens)} fields")
        frame_id = tokens[0]
        if frame_id in first_line:
            raise FormatError(path, number, f"frame {frame_id} already listed on line "
                              f"{first_line[frame_id]}")
        first_line[frame_id] = number
        ids.append(frame_id)
    return ids


def write_split(path: str | Path, frame_ids: Sequence[str]) -> None:
    """Write one frame id per line. Atomic."""
    if len(set(frame_ids)) != len(frame_ids):
        raise ValueError("a split lists every frame once")
    if any(not fid or fid.split() != [fid] for fid in frame_ids):
        raise ValueError("frame ids must be non-empty and contain no whitespace")
    atomic_write_text(path, "".join(f"{fid}\n" for fid in frame_ids))


def random_split(frame_ids: Sequence[str], val_fraction: float,
                 seed: int) -> tuple[list[str], list[str]]:
    """``(train, val)``: a random share ``val_fraction`` of the frames for validation.

    The same ids, fraction and seed always give the same split (the order of ``frame_ids``
    does not matter); both lists come back sorted.
    """
    if not 0.0 < val_fraction < 1.0:
        raise RoadsightError(f"--val-fraction must lie strictly between 0 and 1, not "
                             f"{val_fraction}")
    ids = sorted(frame_ids)
    n_val = int(np.floor(len(ids) * val_fraction + 0.5))
    if n_val == 0 or n_val == len(ids):
        raise RoadsightError(f"{len(ids)} frames cannot be split {1 - val_fraction:.2f} / "
                             f"{val_fraction:.2f}: one side would be empty")
    order = np.random.default_rng(seed).permutation(len(ids))
    val = sorted(ids[i] for i in order[:n_val])
    chosen = set(val)
    return [fid for fid in ids if fid not in chosen], val
