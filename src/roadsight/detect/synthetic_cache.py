"""Synthetic training frames a preset names (``data.synthetic``), rendered once into a cache.

So that one ``detect train`` command does everything: the first run renders the frames, every
later run with the same parameters reuses them. The folder name holds every parameter that
changes the pixels or labels, plus a renderer tag to bump when the renderer's output changes;
the folder appears only complete (rendered under a temporary name, then renamed), so an
interrupted render is redone, never half-used.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from roadsight.detect.config import SyntheticData

RENDERER_TAG = "r2"  # r2: label thresholds in KITTI pixels at any render size


def cache_root() -> Path:
    """``$ROADSIGHT_CACHE`` or ``~/.cache/roadsight``."""
    return Path(os.environ.get("ROADSIGHT_CACHE") or Path.home() / ".cache" / "roadsight")


def cache_key(spec: SyntheticData) -> str:
    """Folder name of the frames ``spec`` describes (``share`` changes no pixel: not in it)."""
    look = "" if spec.car_look == "plain" else f"-cars-{spec.car_look}"
    return (f"synth-object-{RENDERER_TAG}-{spec.frames}f-seed{spec.seed}-rand{spec.randomize}"
            f"-{spec.width}x{spec.height}{look}")


def synthetic_root(spec: SyntheticData, progress: bool = True) -> Path:
    """The KITTI object root of ``spec``'s frames, rendered now if not cached yet."""
    from roadsight.synth.camera import Camera
    from roadsight.synth.object_set import write_object_set

    folder = cache_root() / cache_key(spec)
    if (folder / "ImageSets" / "val.txt").exists():
        return folder
    partial = folder.with_name(folder.name + f".partial-{os.getpid()}")
    shutil.rmtree(partial, ignore_errors=True)
    if progress:
        print(f"rendering {spec.frames} synthetic frames into {folder} (once)", flush=True)
    write_object_set(partial, spec.frames, spec.seed, Camera.kitti(spec.width, spec.height),
                     randomize=spec.randomize, car_look=spec.car_look)
    try:
        partial.rename(folder)
    except OSError:  # another process finished the same frames first: theirs are identical
        shutil.rmtree(partial, ignore_errors=True)
    return folder
