"""Reading a video file as RGB frames (OpenCV), for every command that takes a video.

OpenCV decodes what its wheel's FFmpeg build supports (``.mp4``, ``.avi``, ``.mov``, ``.mkv``
in practice) and returns BGR: frames are flipped to RGB here, so no BGR ever leaves this
module (the house rule). A file OpenCV cannot open is a :class:`RoadsightError` raised before
the first frame, so a command fails before writing anything.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from roadsight.core.errors import RoadsightError

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv")


def is_video(path: str | Path) -> bool:
    """A file whose suffix names a video container."""
    path = Path(path)
    return path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES


def _open(path: Path):
    import cv2

    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise RoadsightError(f"{path}: cannot open the video")
    return capture


def video_fps(path: str | Path) -> float | None:
    """The frame rate a video declares; None when it declares none (OpenCV reports 0)."""
    import cv2

    capture = _open(Path(path))
    try:
        fps = float(capture.get(cv2.CAP_PROP_FPS))
    finally:
        capture.release()
    return fps if fps > 0 else None


def read_video(path: str | Path) -> Iterator[np.ndarray]:
    """The frames of a video as RGB uint8 ``H×W×3``, in order; opened before the first."""
    capture = _open(Path(path))
    return _frames(capture)


def _frames(capture) -> Iterator[np.ndarray]:
    try:
        while True:
            ok, bgr = capture.read()
            if not ok:
                break
            yield bgr[:, :, ::-1].copy()
    finally:
        capture.release()
