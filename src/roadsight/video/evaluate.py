"""Per-frame detection AP of a temporal model on tracking sequences (Tables 4.1 / 4.2).

Each sequence is streamed online, frame by frame, from a ``reset()``; every frame's
detections are scored with the one KITTI object evaluator (``metrics.kitti_object``) against
the tracking labels seen as object labels (``formats.kitti_tracking.CONVERSION_NOTE``).
FPS is the model's time per frame (image decoding excluded), batch 1, as the document reports.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from roadsight.core.errors import RoadsightError
from roadsight.detect.evaluate import detections_to_labels, metrics_of
from roadsight.detect.predictor import to_input
from roadsight.formats.kitti_object import ObjectLabels, read_image
from roadsight.formats.kitti_tracking import KittiTrackingRoot, object_frames
from roadsight.video.candidates import FrameCandidates

EVALUATED = ("Car", "Pedestrian", "Cyclist")


@dataclass
class StreamResult:
    """Per-frame ground truth and detections of the streamed sequences, and the model time."""

    frame_ids: list[str]
    gt: list[ObjectLabels]
    detections: list[ObjectLabels]
    seconds: float

    @property
    def fps(self) -> float:
        return len(self.frame_ids) / self.seconds if self.seconds else 0.0


def _frames(root: KittiTrackingRoot, sequences: Sequence[str], n_frames: dict[str, int] | None,
            size: tuple[int, int], device: str, desc: str, progress: bool):
    """Every frame of ``sequences`` in order: (name, labels, decoded RGB, network input)."""
    for name, labels in tqdm(object_frames(root, sequences, n_frames), desc=desc,
                             disable=not progress, leave=False):
        seq, _, number = name.rpartition("_")
        rgb = read_image(root.image_path(seq, int(number)))
        yield name, labels, rgb, to_input([rgb], size).to(device)


@torch.no_grad()
def stream_sequences(model, root: str | Path, sequences: Sequence[str], device: str = "cpu",
                     n_frames: dict[str, int] | None = None, progress: bool = False,
                     ) -> StreamResult:
    """Run ``model`` (a ``TemporalDetector``) online over every frame of ``sequences``."""
    root = KittiTrackingRoot(root)
    model.eval().to(device)
    classes = model.detector.classes
    size = tuple(model.detector.input_size)
    ids, gt, found, seconds = [], [], [], 0.0
    current = None
    for name, labels, rgb, images in _frames(root, sequences, n_frames, size, device,
                                             "stream", progress):
        seq = name.rpartition("_")[0]
        if seq != current:
            model.reset()
            current = seq
        start = time.perf_counter()
        detection = model(images, original_sizes=[rgb.shape[:2]])[0]
        seconds += time.perf_counter() - start
        ids.append(name)
        gt.append(labels)
        found.append(detections_to_labels({k: v.cpu().numpy() for k, v in detection.items()},
                                          classes))
    return StreamResult(ids, gt, found, seconds)


@dataclass
class ObservedFrames:
    """The frozen detector's observation of every frame of some sequences, made once.

    ``observations[i]`` is ``model.observe`` of frame ``frame_ids[i]`` (float32, on the CPU),
    ``sizes[i]`` its original (height, width): what ``stream_observed`` replays into any
    temporal model built on the same detector with the same ``top_k`` and tap.
    """

    frame_ids: list[str]
    gt: list[ObjectLabels]
    observations: list[FrameCandidates]
    sizes: list[tuple[int, int]]
    top_k: int
    tap: str


@torch.no_grad()
def observe_sequences(model, root: str | Path, sequences: Sequence[str], device: str = "cpu",
                      n_frames: dict[str, int] | None = None, progress: bool = False,
                      ) -> ObservedFrames:
    """``model.observe`` of every frame of ``sequences``, read as ``stream_sequences`` reads."""
    root = KittiTrackingRoot(root)
    model.eval().to(device)
    size = tuple(model.detector.input_size)
    ids, gt, seen, sizes = [], [], [], []
    for name, labels, rgb, images in _frames(root, sequences, n_frames, size, device,
                                             "observe", progress):
        seen.append(model.observe(images).to("cpu"))
        ids.append(name)
        gt.append(labels)
        sizes.append(tuple(rgb.shape[:2]))
    return ObservedFrames(ids, gt, seen, sizes, model.config.top_k, model.tap)


@torch.no_grad()
def stream_observed(model, observed: ObservedFrames, device: str = "cpu") -> StreamResult:
    """``stream_sequences`` on frames observed beforehand: the same detections, less work.

    ``seconds`` counts only the temporal part and post-processing (the detector's share was
    paid once in ``observe_sequences``), so measure FPS with ``stream_sequences``.
    """
    if (model.config.top_k, model.tap) != (observed.top_k, observed.tap):
        raise RoadsightError(f"frames observed with top_k={observed.top_k}, tap "
                             f"{observed.tap!r}; this model needs top_k={model.config.top_k}, "
                             f"tap {model.tap!r}")
    model.eval().to(device)
    classes = model.detector.classes
    found, seconds, current = [], 0.0, None
    for name, obs, size in zip(observed.frame_ids, observed.observations, observed.sizes,
                               strict=True):
        seq = name.rpartition("_")[0]
        if seq != current:
            model.reset()
            current = seq
        start = time.perf_counter()
        detection = model.forward_observed(obs.to(device), [size])[0]
        seconds += time.perf_counter() - start
        found.append(detections_to_labels({k: v.cpu().numpy() for k, v in detection.items()},
                                          classes))
    return StreamResult(list(observed.frame_ids), list(observed.gt), found, seconds)


def evaluate_stream(result: StreamResult, classes: Sequence[str]):
    """KITTI object evaluation of a stream (``KittiObjectResult``) on the evaluated classes."""
    from roadsight.metrics.kitti_object import evaluate_arrays

    chosen = tuple(c for c in classes if c in EVALUATED) or tuple(classes)
    return evaluate_arrays(result.gt, result.detections, classes=chosen)


def evaluate_temporal(model, root: str | Path, sequences: Sequence[str], device: str = "cpu",
                      n_frames: dict[str, int] | None = None) -> dict[str, float]:
    """Flat metrics (``map_r40``, per class x difficulty, ``fps``) for training logs."""
    stream = stream_sequences(model, root, sequences, device, n_frames)
    metrics = metrics_of(evaluate_stream(stream, model.detector.classes))
    metrics["fps"] = stream.fps
    return metrics


def table_rows(results: dict[str, tuple[object, float]]) -> str:
    """Table 4.1-style text: per variant AP Easy/Moderate/Hard per class, mAP, FPS.

    The evaluator scores a class only if the model detected it at least once; such a class
    shows ``-`` in that row (and counts 0 in its mAP, as the evaluator defines).
    """
    classes = list(dict.fromkeys(c for result, _ in results.values() for c in result.classes))
    header = f"{'model':<10}" + "".join(f"{c[:10]:>21}" for c in classes) + \
        f"{'mAP':>8}{'FPS':>8}"
    sub = f"{'':<10}" + "".join(f"{'E':>7}{'M':>7}{'H':>7}" for _ in classes)
    lines = [header, sub]
    for name, (result, fps) in results.items():
        cells = "".join(f"{result.classes[c][d].ap_r40:7.2f}" if c in result.classes
                        else f"{'-':>7}" for c in classes for d in ("easy", "moderate", "hard"))
        lines.append(f"{name:<10}{cells}{result.map_r40:8.2f}{fps:8.1f}")
    return "\n".join(lines)
