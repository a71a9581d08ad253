"""The comparison video of chapter 5: each frame with the true (green) and predicted (red)
steering drawn as arrows from the bonnet, above a running plot of both signals.

Written as an ``.mp4`` (the shared writer, ``roadsight.report.video``) or as an animated GIF
(any other name: no codec needed, plays in any browser)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from roadsight.report.video import VIDEO_SUFFIX, write_gif, write_mp4

STRIP = 60  # pixels of running plot under the frame
HISTORY = 100  # frames shown in the running plot


def draw_frame(frame: np.ndarray, truth: np.ndarray, predicted: np.ndarray, index: int,
               max_angle_deg: float = 25.0):
    """One overlay image (PIL) for frame ``index`` of the ``truth``/``predicted`` series."""
    from PIL import Image, ImageDraw

    h, w = frame.shape[:2]
    canvas = Image.new("RGB", (w, h + STRIP), (20, 20, 20))
    canvas.paste(Image.fromarray(frame), (0, 0))
    draw = ImageDraw.Draw(canvas)
    base = (w / 2, h - 4)
    length = 0.4 * h
    for value, colour in ((truth[index], (40, 220, 40)), (predicted[index], (230, 40, 40))):
        angle = math.radians(float(np.clip(value, -1.5, 1.5)) * max_angle_deg * 2)
        tip = (base[0] + length * math.sin(angle), base[1] - length * math.cos(angle))
        draw.line([base, tip], fill=colour, width=3)
    lo = max(0, index - HISTORY + 1)
    scale = (STRIP - 8) / 2
    for series, colour in ((truth, (40, 220, 40)), (predicted, (230, 40, 40))):
        values = np.clip(series[lo:index + 1], -1, 1)
        points = [(w * (i / (HISTORY - 1)), h + STRIP / 2 - scale * v)
                  for i, v in enumerate(values)]
        if len(points) > 1:
            draw.line(points, fill=colour, width=1)
    draw.text((4, h + 2), f"true {truth[index]:+.2f}  pred {predicted[index]:+.2f}",
              fill=(230, 230, 230))
    return canvas


def write_comparison(path: str | Path, frames: list[np.ndarray], truth: np.ndarray,
                     predicted: np.ndarray, fps: int = 10) -> None:
    """The overlays as an ``.mp4`` video if ``path`` ends so, else as an animated GIF."""
    if Path(path).suffix.lower() == VIDEO_SUFFIX:
        write_mp4((np.asarray(draw_frame(f, truth, predicted, i)) for i, f in enumerate(frames)),
                  path, fps)
        return
    write_comparison_gif(path, frames, truth, predicted, fps)


def write_comparison_gif(path: str | Path, frames: list[np.ndarray], truth: np.ndarray,
                         predicted: np.ndarray, fps: int = 10) -> None:
    """An animated GIF (no codec needed) of the overlays (the shared writer)."""
    if frames:
        write_gif((np.asarray(draw_frame(f, truth, predicted, i)) for i, f in enumerate(frames)),
                  path, fps)
