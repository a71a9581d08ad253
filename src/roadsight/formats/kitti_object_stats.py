"""What a KITTI object data set contains: frames, objects per class and difficulty, image sizes.

``roadsight data check`` prints these numbers, and the synthetic world compares its own
output with them, so both read one function, :func:`object_statistics`.

Difficulty follows the official devkit (``evaluate_object.cpp``, current rules): a ground-truth
box takes part in a difficulty when its height ``y2 - y1`` is strictly greater than the
minimum (a 40.0 px box is not Easy), its occlusion level is at most the maximum and its
truncation at most the maximum. The levels are nested (Easy boxes also count in Moderate and
Hard), so each object has one *level*: the easiest difficulty it passes, or "ignored".
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from roadsight.core.errors import FormatError, RoadsightError
from roadsight.formats.kitti_object import ObjectLabels, read_calib, read_labels_stacked
from roadsight.formats.kitti_object_image import image_size, read_image
from roadsight.formats.kitti_object_layout import KittiObjectRoot
from roadsight.formats.kitti_object_lines import OBJECT_TYPES

DIFFICULTIES = ("easy", "moderate", "hard")
MIN_HEIGHT = (40.0, 25.0, 25.0)  # px, strict '>' (devkit)
MAX_OCCLUSION = (0, 1, 2)
MAX_TRUNCATION = (0.15, 0.30, 0.50)
LEVELS = (*DIFFICULTIES, "ignored")
# Classes with a difficulty; DontCare regions are only counted.
OBJECT_CLASSES = tuple(t for t in OBJECT_TYPES if t != "DontCare")


def difficulty_levels(labels: ObjectLabels) -> np.ndarray:
    """(N,) int64: 0 Easy, 1 Moderate, 2 Hard, 3 ignored (fails every difficulty)."""
    height = labels.bbox[:, 3] - labels.bbox[:, 1]
    level = np.full(len(labels), len(DIFFICULTIES), dtype=np.int64)
    # Hardest first, so that each easier difficulty a box also passes overwrites its level.
    for index in reversed(range(len(DIFFICULTIES))):
        passes = ((height > MIN_HEIGHT[index]) & (labels.occluded <= MAX_OCCLUSION[index])
                  & (labels.truncated <= MAX_TRUNCATION[index]))
        level[passes] = index
    return level


def object_statistics(root: str | Path | KittiObjectRoot, frames: Sequence[str] | None = None,
                      *, verify: bool = False, progress: bool = False) -> dict:
    """Statistics of a KITTI root (all frames of ``image_2``, or the ids in ``frames``).

    Every label file is parsed (a bad one raises its FormatError). With ``verify`` every
    image is decoded completely, every calibration file parsed, and label or calibration
    files without an image are errors; without it image sizes come from the file headers.
    Returns a JSON-ready dict:

    - ``frames``; ``objects``: count per type; ``per_frame``: count per type / frames;
    - ``levels``: per class, objects whose easiest difficulty is easy / moderate / hard, or
      ignored; ``counted``: per class and difficulty, the boxes the evaluator counts there
      (nested: moderate includes easy);
    - ``shares``: per class with objects, of all its objects the share that is Moderate but
      not Easy, occluded (level >= 1) and truncated (> 0.15);
    - ``image_sizes``: ``"WxH"`` -> frames, largest count first.
    """
    kitti = root if isinstance(root, KittiObjectRoot) else KittiObjectRoot(root)
    listed = frames is not None
    frame_ids = list(frames) if listed else kitti.frame_ids()
    if not frame_ids:  # statistics of nothing would read as a valid, empty data set
        raise RoadsightError("no frames to check: the list of frames is empty" if listed
                             else f"{kitti.image_dir}: no images (*.png)")
    if verify and not listed:
        _check_no_orphans(kitti, frame_ids)
    labels = read_labels_stacked([kitti.label_path(fid) for fid in frame_ids]).labels
    sizes: Counter[str] = Counter()
    for fid in tqdm(frame_ids, desc="checking frames", disable=not progress, unit="frame"):
        if verify:
            read_calib(kitti.calib_path(fid))
            height, width = read_image(kitti.image_path(fid)).shape[:2]
        else:
            width, height = image_size(kitti.image_path(fid))
        sizes[f"{width}x{height}"] += 1
    return _summarize(labels, len(frame_ids), sizes)


def _check_no_orphans(kitti: KittiObjectRoot, frame_ids: list[str]) -> None:
    known = set(frame_ids)
    for folder in (kitti.label_dir, kitti.calib_dir):
        if not folder.is_dir():
            raise FormatError(folder, None, "folder missing")
        for path in sorted(folder.glob("*.txt")):
            if path.stem not in known:
                raise FormatError(path, None, f"no image {kitti.image_path(path.stem).name} "
                                  "for this file")


def _summarize(labels: ObjectLabels, n_frames: int, sizes: Counter[str]) -> dict:
    level = difficulty_levels(labels)
    objects, levels, counted, shares, per_frame = {}, {}, {}, {}, {}
    for kind in OBJECT_TYPES:
        mine = labels.type == kind
        n = int(mine.sum())
        objects[kind] = n
        per_frame[kind] = n / n_frames if n_frames else 0.0
        if kind not in OBJECT_CLASSES:
            continue
        by_level = np.bincount(level[mine], minlength=len(LEVELS))
        levels[kind] = {name: int(c) for name, c in zip(LEVELS, by_level, strict=True)}
        counted[kind] = {name: int(by_level[: i + 1].sum()) for i, name in enumerate(DIFFICULTIES)}
        if n:
            shares[kind] = {
                "moderate_not_easy": float(by_level[1] / n),
                "occluded": float((labels.occluded[mine] >= 1).mean()),
                "truncated": float((labels.truncated[mine] > MAX_TRUNCATION[0]).mean()),
            }
    return {
        "frames": n_frames,
        "objects": objects,
        "per_frame": per_frame,
        "levels": levels,
        "counted": counted,
        "shares": shares,
        "image_sizes": dict(sizes.most_common()),
    }
