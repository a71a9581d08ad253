"""Demo stages for video: synthetic sequences, per-frame AP, trackers compared, a clip."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

TRACKERS = (("SORT", "sort"), ("ours (ByteTrack + OC-SORT recovery)", "bytetrack"))
TEMPORAL_NAMES = {"FD": "F&D"}


def synth_tracking(folder: Path, sequences: int, frames: int, seed: int, workers: int,
                   size: tuple[int, int] | None) -> dict[str, Any]:
    """Render KITTI tracking sequences (train / val seqmaps) with the synthetic world."""
    from roadsight.report.contact_sheet import contact_sheet
    from roadsight.synth.camera import Camera
    from roadsight.synth.tracking_set import write_tracking_set

    camera = Camera.kitti(*size) if size else Camera.kitti()
    split = write_tracking_set(folder / "kitti", sequences, frames, seed, camera, workers)
    contact_sheet(folder / "kitti", folder / "preview.png", frames=4)
    return {"root": str(folder / "kitti" / "training"), "split": split, "frames": frames}


def tracking_eval(folder: Path, root: Path, checkpoint: Path, video_checkpoint: Path,
                  seed: int) -> dict[str, Any]:
    """Base per-frame AP on the val sequences, then SORT vs ours on three detection sources.

    The sources: the still-image detector alone (Base), the temporal detector trained by the
    video stage (``video_checkpoint``; tracking is what chapter 4 is for), and the labels with
    misses, jitter and false positives (the trackers' upper range). The clip shows our
    tracker on the temporal detector's detections.
    """
    from roadsight.core.checkpoint import load_model
    from roadsight.formats.kitti_tracking import (
        CONVERSION_NOTE,
        KittiTrackingRoot,
        read_tracking_labels,
        write_tracking_results,
    )
    from roadsight.metrics.tracking import evaluate_kitti_tracking, per_frame_ap
    from roadsight.track.perturb import PerturbConfig, perturb_sequence
    from roadsight.track.runner import build_tracker, track_folder
    from roadsight.video.model import TemporalDetector, VideoModelConfig
    from roadsight.video.predict import write_stream
    from roadsight.video.train import load_frozen_detector, split_sequences

    tracking_root = KittiTrackingRoot(root)
    seqmap = tracking_root.seqmap_path("val")
    sequences = split_sequences(root, "val")
    detector, _ = load_frozen_detector(checkpoint)
    base = TemporalDetector(detector, VideoModelConfig(variant="base"))
    write_stream(base, root, sequences, folder / "det-detector")
    ap = per_frame_ap(root, folder / "det-detector", seqmap)
    temporal = load_model(video_checkpoint, task="video")
    temporal_name = TEMPORAL_NAMES.get(temporal.config.variant, temporal.config.variant)
    write_stream(temporal, root, sequences, folder / "det-temporal")

    perturbed = folder / "det-perturbed"
    for name in sequences:
        labels = read_tracking_labels(tracking_root.label_path(name))
        rng = np.random.default_rng([seed, *name.encode()])
        write_tracking_results(perturbed / f"{name}.txt",
                               perturb_sequence(labels, PerturbConfig(), rng))
    rows = []
    for source, det_dir in (("detector alone (Base)", folder / "det-detector"),
                            (f"temporal detector ({temporal_name})", folder / "det-temporal"),
                            ("labels with misses, jitter, false positives", perturbed)):
        for label, name in TRACKERS:
            out = folder / "tracks" / det_dir.name / name
            track_folder(det_dir, out, build_tracker(name), seqmap, progress=False)
            result = evaluate_kitti_tracking(root, out, seqmap, classes=("car", "pedestrian"))
            for cls, values in result.classes.items():
                rows.append([source, label, cls, values["HOTA"], values["DetA"],
                             values["AssA"], values["MOTA"], values["IDSW"], values["IDF1"]])
    clip = _annotated_clip(folder / "clip.gif", tracking_root, next(iter(sequences)),
                           folder / "det-temporal")
    return {"note": CONVERSION_NOTE, "ap_table": ap.table(), "ap_map_r40": ap.map_r40,
            "ap_rows": _ap_rows(ap), "tracking_rows": rows, "clip": str(clip),
            "sequences": list(sequences), "temporal": temporal_name}


def _ap_rows(result) -> list[list[Any]]:
    from roadsight.demo.stages_detection import ap_rows

    return ap_rows(result.to_json_dict())


def _annotated_clip(path: Path, root, sequence: str, det_dir: Path) -> Path:
    """A GIF of one val sequence: our tracker on ``det_dir``'s detections (boxes, ids, trails)."""
    from roadsight.formats.kitti_object import read_image
    from roadsight.formats.kitti_tracking import read_tracking_results
    from roadsight.report.video import write_gif
    from roadsight.track.annotate import TrackDrawer
    from roadsight.track.runner import build_tracker

    detections = read_tracking_results(det_dir / f"{sequence}.txt")
    tracker = build_tracker("bytetrack")
    tracker.reset()
    draw = TrackDrawer()
    n_frames = root.frame_count(sequence) or int(detections.frame.max()) + 1

    def frames():
        for frame in range(min(n_frames, 60)):
            rows = detections.at_frame(frame)
            tracks = tracker.update(rows.bbox, rows.score, rows.type)
            yield draw(read_image(root.image_path(sequence, frame)), tracks)

    write_gif(frames(), path, fps=10.0)
    return path
