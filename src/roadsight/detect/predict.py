"""``detect predict``: run a detector on an image, a folder, a KITTI root or a video.

Outputs under ``out``: ``data/<name>.txt`` KITTI result files (16 fields, 2D placeholders;
``roadsight eval kitti-object`` reads them) and the frames with their boxes drawn. Still
images are drawn to ``images/<name>.png``; a video's frames (named ``000000``, ``000001``,
... in order) are drawn into one annotated video, ``<out>/<video name>.mp4``, written by the
same mp4 writer as ``track predict`` (``report.video``). A folder's drawn frames can be
written as a video too (``video=``), e.g. a KITTI tracking sequence's ``image_02/0000``.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from roadsight.core.errors import RoadsightError
from roadsight.detect.draw import draw_detections, save_png
from roadsight.detect.evaluate import detections_to_labels
from roadsight.detect.predictor import Predictor
from roadsight.formats.kitti_object import KittiObjectRoot, read_image, write_results
from roadsight.formats.video import VIDEO_SUFFIXES, is_video, read_video, video_fps
from roadsight.report.video import VIDEO_SUFFIX, write_mp4

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
DEFAULT_FPS = 10.0  # KITTI's frame rate, for a folder of frames


def image_sources(source: str | Path) -> list[Path]:
    """The images of ``source``: one image file, a folder of images, or a KITTI root."""
    source = Path(source)
    if source.is_file():
        if source.suffix.lower() not in IMAGE_SUFFIXES:
            raise RoadsightError(f"{source}: not an image ({', '.join(IMAGE_SUFFIXES)}) or a "
                                 f"video ({', '.join(VIDEO_SUFFIXES)})")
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


@dataclass
class PredictRun:
    """What a prediction wrote: frames, boxes drawn (score >= the draw score), outputs."""

    unit: str  # "images" or, for a video source, "frames"
    frames: int = 0
    boxes: int = 0
    outputs: list[Path] = field(default_factory=list)


def predict_source(predictor: Predictor, source: str | Path, out: str | Path,
                   draw_score: float = 0.3, video: str | Path | None = None,
                   fps: float | None = None, progress: bool = True) -> PredictRun:
    """Detect on every frame of ``source``; write result files and the drawn frames.

    A video ``source`` is drawn into ``video`` (default ``out/<name>.mp4``) at ``fps``
    (default: the source's own rate); images are drawn to ``out/images/`` and, when
    ``video`` is given, also into that video (default 10 frames/s). A source that cannot be
    read (no images, a video OpenCV cannot open) fails before anything is written.
    """
    out, source = Path(out), Path(source)
    if video is not None and Path(video).suffix.lower() != VIDEO_SUFFIX:
        raise RoadsightError(f"{video}: the annotated video is written as {VIDEO_SUFFIX}")
    if is_video(source):
        decoded = read_video(source)  # opened here: a bad file fails before any output
        frames = ((f"{i:06d}", rgb) for i, rgb in enumerate(decoded))
        video = Path(video) if video is not None else out / f"{source.stem}{VIDEO_SUFFIX}"
        fps = fps or video_fps(source) or DEFAULT_FPS
        drawn_dir = None
    else:
        paths = image_sources(source)
        frames = ((path.stem, read_any_image(path)) for path in paths)
        fps = fps or DEFAULT_FPS
        drawn_dir = out / "images"
    outputs = [out / "data", *([drawn_dir] if drawn_dir else []),
               *([Path(video)] if video is not None else [])]
    run = PredictRun("images" if drawn_dir else "frames", outputs=outputs)
    drawn = _detect_and_draw(predictor, frames, out, drawn_dir, draw_score, run, progress)
    if video is None:
        for _ in drawn:
            pass
    else:
        write_mp4(drawn, video, fps)
    return run


def _detect_and_draw(predictor: Predictor, frames: Iterable[tuple[str, np.ndarray]],
                     out: Path, drawn_dir: Path | None, draw_score: float, run: PredictRun,
                     progress: bool) -> Iterator[np.ndarray]:
    """Detect, write ``data/<name>.txt`` (and ``drawn_dir/<name>.png``); yield the drawing."""
    for name, rgb in tqdm(frames, desc="predict", disable=not progress, leave=False):
        detection = predictor([rgb])[0]
        write_results(out / "data" / f"{name}.txt",
                      detections_to_labels(detection, predictor.classes))
        drawing = draw_detections(rgb, detection, predictor.classes, draw_score)
        if drawn_dir is not None:
            save_png(drawn_dir / f"{name}.png", drawing)
        run.frames += 1
        run.boxes += int((detection["scores"] >= draw_score).sum())
        yield drawing
