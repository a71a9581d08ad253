"""``detect predict``: run a detector on an image, a folder or a KITTI root; write results.

Outputs under ``out``: ``data/<name>.txt`` KITTI result files (16 fields, 2D placeholders;
``roadsight eval kitti-object`` reads them) and ``images/<name>.png`` with the boxes drawn.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from roadsight.core.errors import RoadsightError
from roadsight.detect.draw import draw_detections, save_png
from roadsight.detect.evaluate import detections_to_labels
from roadsight.detect.predictor import Predictor
from roadsight.formats.kitti_object import KittiObjectRoot, read_image, write_results

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def image_sources(source: str | Path) -> list[Path]:
    """The images of ``source``: one image file, a folder of images, or a KITTI root."""
    source = Path(source)
    if source.is_file():
        if source.suffix.lower() not in IMAGE_SUFFIXES:
            raise RoadsightError(f"{source}: not an image ({', '.join(IMAGE_SUFFIXES)})")
        return [source]
    if not source.is_dir():
        raise RoadsightError(f"{source}: no such file or folder")
    folder = source
    if (source / "image_2").is_dir() or (source / "training" / "image_2").is_dir():
        folder = KittiObjectRoot(source).image_dir
    images = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not images:
        raise RoadsightError(f"{folder}: no images")
    return images


def read_any_image(path: Path) -> np.ndarray:
    """RGB uint8 of a PNG (the strict KITTI reader) or another image format (Pillow)."""
    if path.suffix.lower() == ".png":
        return read_image(path)
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"))


def predict_source(predictor: Predictor, source: str | Path, out: str | Path,
                   draw_score: float = 0.3, progress: bool = True
                   ) -> Iterator[tuple[Path, dict[str, np.ndarray]]]:
    """Detect on every image of ``source``; write result files and drawings; yield each."""
    out = Path(out)
    for path in tqdm(image_sources(source), desc="predict", disable=not progress, leave=False):
        rgb = read_any_image(path)
        detection = predictor([rgb])[0]
        write_results(out / "data" / f"{path.stem}.txt",
                      detections_to_labels(detection, predictor.classes))
        save_png(out / "images" / f"{path.stem}.png",
                 draw_detections(rgb, detection, predictor.classes, draw_score))
        yield path, detection
