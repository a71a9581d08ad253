"""Drawing detections on frames (class colours, scores), for ``detect predict`` and galleries."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from roadsight.core.atomic import atomic_write_bytes

# Fixed colours per KITTI class, so the same class looks the same in every picture.
CLASS_COLOURS = {"Car": (255, 64, 64), "Pedestrian": (64, 200, 255), "Cyclist": (255, 200, 0),
                 "Van": (255, 128, 192), "Truck": (160, 96, 255), "Person_sitting": (0, 160, 255),
                 "Tram": (128, 255, 128), "Misc": (200, 200, 200)}


def draw_detections(rgb: np.ndarray, detection: dict[str, np.ndarray],
                    classes: Sequence[str], min_score: float = 0.0) -> np.ndarray:
    """A copy of ``rgb`` with every box at or above ``min_score`` drawn and labelled."""
    image = Image.fromarray(rgb)
    pen = ImageDraw.Draw(image)
    for box, score, label in zip(detection["boxes"], detection["scores"], detection["labels"],
                                 strict=True):
        if score < min_score:
            continue
        name = classes[int(label) - 1]
        colour = CLASS_COLOURS.get(name, (255, 255, 255))
        x1, y1, x2, y2 = (float(v) for v in box)
        pen.rectangle([x1, y1, x2, y2], outline=colour, width=2)
        pen.text((x1 + 2, max(0.0, y1 - 11)), f"{name} {score:.2f}", fill=colour)
    return np.asarray(image)


def save_png(path: str | Path, rgb: np.ndarray) -> None:
    """PNG written atomically."""
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="PNG")
    atomic_write_bytes(path, buffer.getvalue())
