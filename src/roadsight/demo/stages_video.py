"""Demo stage for chapter 4: train the temporal detector and compare it with Base (Table 4.1).

The frozen still-image detector's candidates are cached once per training frame and augmented
view (``video.cache``, ``data.cached_views``), so the stage's cost is one detector pass per
view over the training frames (~0.1 s CPU a frame at 624x192), the LSTM's steps (~0.3 s CPU
a step for F&D at batch 4 clips of 8 frames, 64 slots) and two streaming passes over the val
sequences. Both rows are measured by the same online streaming evaluation as ``roadsight video
val``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from roadsight.report.html import Report

PRESET = "fd"
# Measured on the synthetic world with the demo's detector: F&D is the best variant, as in
# the document (see the video issue's closing note for the D / F / F&D table).
STEPS = 600
DIFFICULTIES = ("easy", "moderate", "hard")
# The document's column order (Table 4.1): Car, Cyclist, Pedestrian.
TABLE_CLASSES = ("Car", "Cyclist", "Pedestrian")
HEADER = ["model", "mAP|R40", "FPS",
          *(f"{c} {d[0].upper()}" for c in TABLE_CLASSES for d in DIFFICULTIES)]
# Source document, Table 4.1 (VGG16 backbone, real KITTI, 11-point AP, a GPU): model, mAP,
# FPS, then AP E/M/H of Car, Cyclist, Pedestrian.
DOCUMENT_ROWS = [
    ["Base", 85.6, 17.3, 92.3, 85.6, 82.8, 85.6, 76.3, 75.6, 80.4, 72.3, 67.4],
    ["D", 86.7, 16.5, 92.5, 86.7, 83.4, 85.7, 76.7, 75.8, 81.4, 73.5, 67.9],
    ["F", 88.5, 12.1, 95.4, 87.9, 82.6, 86.9, 77.5, 75.8, 82.3, 75.8, 68.3],
    ["F&D", 89.3, 10.2, 95.7, 88.3, 84.5, 86.3, 78.6, 76.6, 82.5, 77.8, 74.2],
]
_SHOWN = {"FD": "F&D"}


def table_row(name: str, result, fps: float) -> list[Any]:
    """One Table 4.1 row; a class the model never detected is ``-`` (it counts 0 in mAP)."""
    cells: list[Any] = []
    for cls in TABLE_CLASSES:
        scored = result.classes.get(cls)
        cells += [round(float(scored[d].ap_r40), 2) if scored else "-" for d in DIFFICULTIES]
    return [name, round(float(result.map_r40), 2), round(fps, 1), *cells]


def train_and_compare(folder: Path, tracking_root: Path, detector_ckpt: Path, seed: int,
                      steps: int = STEPS, overrides: Sequence[str] = ()) -> dict[str, Any]:
    """Train F&D on the train sequences, then score Base and it on the val sequences.

    ``overrides`` are ``key=value`` edits of the video config (tests shrink the model).
    """
    import time

    import torch

    from roadsight.core.checkpoint import load_model
    from roadsight.core.config import apply_overrides
    from roadsight.formats.kitti_tracking import CONVERSION_NOTE
    from roadsight.report.pr_curves import write_pr_curves
    from roadsight.video.config import load_video_config
    from roadsight.video.evaluate import evaluate_stream, stream_sequences
    from roadsight.video.model import TemporalDetector, VideoModelConfig
    from roadsight.video.train import load_frozen_detector, split_sequences, train

    torch.set_num_threads(2)
    config = apply_overrides(load_video_config(PRESET),
                             [f"seed={seed}", f"loop.steps={steps}", *overrides])
    started = time.perf_counter()
    result, _ = train(config, detector_ckpt, tracking_root, folder / "run")
    train_s = time.perf_counter() - started
    trained = load_model(result.last_path, task="video")

    detector, _ = load_frozen_detector(detector_ckpt)
    val = split_sequences(tracking_root, config.data.val_split)
    models = {"Base": TemporalDetector(detector, VideoModelConfig(variant="base")),
              _SHOWN.get(trained.config.variant, trained.config.variant): trained}
    rows, plots, frames = [], [], 0
    for name, model in models.items():
        stream = stream_sequences(model, tracking_root, list(val), "cpu", val)
        scored = evaluate_stream(stream, model.detector.classes)
        rows.append(table_row(name, scored, stream.fps))
        frames = len(stream.frame_ids)
        for path in write_pr_curves(scored, folder / "plots" / name.replace("&", "")):
            if path.stem == "pr_car":
                plots.append(str(path))
    train_seqs = split_sequences(tracking_root, config.data.train_split)
    return {"variant": rows[1][0], "preset": PRESET, "steps": result.step,
            "clip_length": config.data.clip_length, "slots": config.model.top_k,
            "cached_views": config.data.cached_views,
            "train_sequences": list(train_seqs), "train_frames": sum(train_seqs.values()),
            "val_sequences": list(val), "val_frames": frames,
            "train_seconds": round(train_s, 1), "checkpoint": str(result.last_path),
            "header": HEADER, "rows": rows, "document_rows": DOCUMENT_ROWS,
            "delta_map": round(rows[1][1] - rows[0][1], 2), "note": CONVERSION_NOTE,
            "plots": plots}


def report_section(report: Report, outcome) -> None:
    """The temporal detector's section: our Table 4.1 rows, the document's, what compares."""
    summary = outcome.summary
    variant = summary["variant"]
    report.heading("Video: LSTM temporal detector vs Base (Table 4.1 style)")
    report.text(f"The slot LSTM ({variant}: detections and visual features) refines the frozen "
                f"detector's top {summary['slots']} pre-NMS candidates frame by frame, online, "
                f"its state following each object by IoU. Trained {summary['steps']} steps on "
                f"clips of {summary['clip_length']} frames from {summary['train_frames']} "
                f"frames of sequences {summary['train_sequences']} "
                f"({summary['train_seconds']:.0f} s, detector candidates cached in "
                f"{summary['cached_views']} views: the plain frames and fixed "
                f"augmentations, one per clip); scored "
                f"per frame on {summary['val_frames']} frames of the val sequences "
                f"{summary['val_sequences']}; {summary['note']}.")
    report.table(summary["header"], summary["rows"],
                 caption=f"this run: AP|R40 in percent, FPS on this CPU (batch 1); {variant} "
                         f"- Base = {summary['delta_map']:+.2f} mAP")
    report.table(summary["header"], summary["document_rows"],
                 caption="source document, Table 4.1 (VGG16, real KITTI)")
    report.text("Comparable: the protocol (per-frame KITTI AP by class and difficulty, mAP "
                "over the three classes, Base and LSTM on the same frames, online inference) "
                "and the question, whether temporal context adds mAP over the still detector. "
                "Not comparable: the values. The document used VGG16 (ImageNet-pretrained, "
                "trained on a GPU) on real KITTI video with 11-point AP; ours is a SqueezeNet "
                "trained from scratch for minutes on synthetic frames, which finds cars but "
                "barely pedestrians and cyclists (their rows stay near 0 and pull the mAP "
                "down), scored with AP|R40 on a few synthetic sequences, FPS on a CPU.",
                note=True)
    for plot in summary["plots"]:
        report.image(plot, alt=f"precision-recall curve {Path(plot).parent.name} car")
