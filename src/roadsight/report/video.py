"""Writing a sequence of RGB frames: an ``.mp4`` video, an animated ``.gif``, or a folder of
numbered PNG images.

One writer for every command that produces a clip (``track predict``, ``drive predict``), so
they share the codec, the atomic naming and the error messages:

- ``.mp4``: OpenCV's ``VideoWriter`` with the ``mp4v`` (MPEG-4 part 2) codec, which the
  ``opencv-python-headless`` wheels ship without extra system libraries. OpenCV writes in
  place, so frames go to a hidden temporary name in the target folder that is renamed onto the
  target only when the video is complete: a crash or an error never leaves a half-written
  file under the requested name (the temporary file is removed).
- ``.gif``: Pillow's animated GIF (256 colours a frame, no codec needed, plays in any browser
  and in a report), written atomically; the frames are held in memory until the file is
  written, so it is for clips, not hours.
- a name without one of those suffixes: a folder of ``000000.png``, ``000001.png``, ... each
  written atomically. A name ending like another video or image format (``.avi``, ``.png``,
  ...) is refused: silently making a folder called ``clip.avi`` is never what was meant.

Frames are (H, W, 3) uint8 RGB, all of one size. MPEG-4 stores colour at half resolution
(4:2:0), so the encoder needs even sizes and would crop an odd row or column: odd frames are
padded with one black row / column instead, keeping every pixel.
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import RoadsightError

VIDEO_SUFFIX = ".mp4"
GIF_SUFFIX = ".gif"
# Suffixes of files we cannot write: a folder of PNGs under such a name would surprise.
_NOT_A_FOLDER = {".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv", ".flv",
                 ".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".apng"}


def frames_target(out: str | Path) -> str:
    """What ``write_frames`` makes of ``out``: ``"mp4"``, ``"gif"`` or ``"folder"``.

    A suffix of another video or image format is a RoadsightError, so a command can check
    its ``--out`` before it does any work.
    """
    path = Path(out)
    suffix = path.suffix.lower()
    if suffix in _NOT_A_FOLDER:
        raise RoadsightError(f"{out}: cannot write {suffix} files; name an .mp4 video, a .gif "
                             "or a folder (for numbered PNG frames)")
    kind = {VIDEO_SUFFIX: "mp4", GIF_SUFFIX: "gif"}.get(suffix, "folder")
    if kind == "folder" and path.exists() and not path.is_dir():
        raise RoadsightError(f"{out}: is a file; PNG frames need a folder (or name an .mp4 / "
                             ".gif)")
    if kind != "folder" and path.is_dir():
        raise RoadsightError(f"{out}: is a folder; the {kind} needs a file name")
    return kind


def write_frames(frames: Iterable[np.ndarray], out: str | Path, fps: float = 10.0) -> int:
    """Write ``frames`` to ``out`` (``.mp4`` video, ``.gif``, else a folder of PNGs); the count."""
    kind = frames_target(out)
    if kind == "mp4":
        return write_mp4(frames, out, fps)
    if kind == "gif":
        return write_gif(frames, out, fps)
    return write_png_folder(frames, out)


def _checked(rgb: np.ndarray, index: int, size: tuple[int, int] | None) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise RoadsightError(f"frame {index}: expected an (H, W, 3) uint8 RGB image, got "
                             f"{rgb.dtype} {rgb.shape}")
    if size is not None and rgb.shape[:2] != size:
        raise RoadsightError(f"frame {index} is {rgb.shape[1]}x{rgb.shape[0]}, the video is "
                             f"{size[1]}x{size[0]}: every frame must have the same size")
    return rgb


def write_mp4(frames: Iterable[np.ndarray], path: str | Path, fps: float = 10.0) -> int:
    """Encode ``frames`` (RGB uint8) as an mp4v video at ``path``; returns the frame count."""
    import cv2

    path = Path(path)
    if not fps > 0:
        raise RoadsightError(f"{path}: the frame rate must be positive, got {fps}")
    path.parent.mkdir(parents=True, exist_ok=True)
    temp = path.with_name(f".{path.stem}.{os.getpid()}.partial{VIDEO_SUFFIX}")
    writer = None
    size = None
    count = 0
    try:
        for rgb in frames:
            rgb = _checked(rgb, count, size)
            if writer is None:
                size = rgb.shape[:2]
                height, width = size[0] + size[0] % 2, size[1] + size[1] % 2
                writer = cv2.VideoWriter(str(temp), cv2.VideoWriter_fourcc(*"mp4v"),
                                         float(fps), (width, height))
                if not writer.isOpened():
                    raise RoadsightError(f"{path}: OpenCV cannot open an mp4v video writer "
                                         f"({width}x{height} at {fps} frames/s)")
                canvas = np.zeros((height, width, 3), np.uint8)
            canvas[:size[0], :size[1]] = rgb[:, :, ::-1]   # RGB -> OpenCV's BGR
            writer.write(canvas)
            count += 1
        if writer is None:
            raise RoadsightError(f"{path}: no frames to write")
        writer.release()
        writer = None
        temp.replace(path)
    finally:
        if writer is not None:
            writer.release()
        temp.unlink(missing_ok=True)
    return count


def write_png_folder(frames: Iterable[np.ndarray], folder: str | Path) -> int:
    """Write ``frames`` as ``folder/000000.png``, ... (each atomically); returns the count."""
    from PIL import Image

    folder = Path(folder)
    count = 0
    for rgb in frames:
        buffer = io.BytesIO()
        Image.fromarray(_checked(rgb, count, None)).save(buffer, format="PNG")
        atomic_write_bytes(folder / f"{count:06d}.png", buffer.getvalue())
        count += 1
    return count


def write_gif(frames: Iterable[np.ndarray], path: str | Path, fps: float = 10.0) -> int:
    """Write ``frames`` (RGB uint8) as an animated, looping GIF at ``path``; the frame count.

    GIF delays are in hundredths of a second, so the frame rate is rounded to that grid.
    """
    from PIL import Image

    path = Path(path)
    if not fps > 0:
        raise RoadsightError(f"{path}: the frame rate must be positive, got {fps}")
    images: list[Image.Image] = []
    size = None
    for rgb in frames:
        rgb = _checked(rgb, len(images), size)
        size = rgb.shape[:2]
        images.append(Image.fromarray(rgb))
    if not images:
        raise RoadsightError(f"{path}: no frames to write")
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:], loop=0,
                   duration=max(10, round(100.0 / fps) * 10))
    atomic_write_bytes(path, buffer.getvalue())
    return len(images)
