"""Tracking a video or an image folder live and drawing the result (``roadsight track predict``).

The detector is passed in as a function (RGB frame -> ``{boxes, scores, labels}`` numpy
dict), so this module needs no model code: any detector, still or temporal, can be tracked.
Each track is drawn in its own colour with its id and a short trail of its recent box
centres. The drawn frames are written by ``roadsight.report.video.write_frames`` (an ``.mp4``
or a folder of numbered PNGs).
"""

from __future__ import annotations

import colorsys
from collections import defaultdict, deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from roadsight.core.errors import RoadsightError
from roadsight.formats.image import decode_rgb
from roadsight.formats.video import is_video, read_video
from roadsight.track.state import FrameTracks, OnlineTracker

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def track_colour(track_id: int) -> tuple[int, int, int]:
    """A stable, well-separated colour per id (golden-ratio hue steps)."""
    r, g, b = colorsys.hsv_to_rgb((track_id * 0.618034) % 1.0, 0.85, 1.0)
    return int(r * 255), int(g * 255), int(b * 255)


def read_frames(source: str | Path) -> Iterator[np.ndarray]:
    """RGB frames of a video file or of the images of a folder (sorted by name)."""
    source = Path(source)
    if source.is_dir():
        paths = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not paths:
            raise RoadsightError(f"{source}: no images ({', '.join(IMAGE_SUFFIXES)})")
        for path in paths:
            yield decode_rgb(path, path)  # a corrupt frame is a FormatError naming it
        return
    if not is_video(source):
        raise RoadsightError(f"{source}: not a folder of images or a video file")
    yield from read_video(source)


def track_stream(detect: Callable[[np.ndarray], dict[str, np.ndarray]],
                 frames: Iterable[np.ndarray], tracker: OnlineTracker,
                 classes: Sequence[str]) -> Iterator[tuple[np.ndarray, FrameTracks]]:
    """(frame, its tracks) for each frame; ``detect`` labels are 1-based into ``classes``."""
    tracker.reset()
    names = np.asarray(classes, "<U14")
    for rgb in frames:
        found = detect(rgb)
        labels = np.asarray(found["labels"], np.int64).reshape(-1)
        yield rgb, tracker.update(np.asarray(found["boxes"], np.float64).reshape(-1, 4),
                                  np.asarray(found["scores"], np.float64).reshape(-1),
                                  names[labels - 1])


class TrackDrawer:
    """Draws boxes, ids and trails; remembers the last ``trail`` centres of every track."""

    def __init__(self, trail: int = 15) -> None:
        self.history: dict[int, deque] = defaultdict(lambda: deque(maxlen=trail))

    def __call__(self, rgb: np.ndarray, tracks: FrameTracks) -> np.ndarray:
        image = Image.fromarray(rgb)
        pen = ImageDraw.Draw(image)
        for track_id, box, cls in zip(tracks.track_id, tracks.boxes, tracks.classes,
                                      strict=True):
            colour = track_colour(int(track_id))
            x1, y1, x2, y2 = (float(v) for v in box)
            trail = self.history[int(track_id)]
            trail.append(((x1 + x2) / 2, y2))
            if len(trail) > 1:
                pen.line(list(trail), fill=colour, width=2)
            pen.rectangle([x1, y1, x2, y2], outline=colour, width=2)
            pen.text((x1 + 2, max(0.0, y1 - 11)), f"{cls} {int(track_id)}", fill=colour)
        return np.asarray(image)
