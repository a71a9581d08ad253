"""Demo stages for still-image data and detection: synthesise, inspect, evaluate."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from roadsight.core.atomic import atomic_write_text
from roadsight.demo.noisy_detections import noisy_detections
from roadsight.formats.kitti_object import (
    KittiObjectRoot,
    read_labels,
    read_split,
    write_results,
)
from roadsight.formats.kitti_object_image import image_size


def synth_object(folder: Path, frames: int, seed: int, workers: int,
                 size: tuple[int, int] | None = None) -> dict[str, Any]:
    """Render a KITTI object data set (``size`` = camera width, height) and summarise it."""
    from roadsight.formats.kitti_object_stats import object_statistics
    from roadsight.report.contact_sheet import contact_sheet
    from roadsight.synth.camera import Camera
    from roadsight.synth.object_set import write_object_set

    camera = Camera.kitti(*size) if size else Camera.kitti()
    root = write_object_set(folder / "kitti", frames=frames, seed=seed, camera=camera,
                            workers=workers)
    stats = object_statistics(root)
    contact_sheet(folder / "kitti", folder / "preview.png", frames=8)
    return {"root": str(folder / "kitti"), "frames": stats["frames"],
            "size": f"{camera.width}x{camera.height}",
            "objects": stats["objects"], "per_frame": stats["per_frame"]}


def simulated_detector_eval(folder: Path, kitti_root: Path, seed: int) -> dict[str, Any]:
    """Score a simulated detector (noisy labels) on the val split with the KITTI protocol.

    This is the measuring stick working end to end before a detector is trained: its numbers
    are those of the noise model, not of a network.
    """
    from roadsight.metrics.kitti_object import evaluate_kitti_object
    from roadsight.report.pr_curves import write_pr_curves

    root = KittiObjectRoot(kitti_root)
    val = read_split(root.split_path("val"))
    rng = np.random.default_rng(seed)
    det_dir = folder / "results"
    for frame_id in val:
        labels = read_labels(root.label_path(frame_id))
        size = image_size(root.image_path(frame_id))
        write_results(det_dir / f"{frame_id}.txt", noisy_detections(labels, rng, size))
    result = evaluate_kitti_object(root.label_dir, det_dir, frames=val)
    atomic_write_text(folder / "kitti_eval.json", json.dumps(result.to_json_dict(), indent=1))
    plots = write_pr_curves(result, folder / "plots")
    return {"table": result.table(), "map_r40": result.map_r40, "map_r11": result.map_r11,
            "rows": ap_rows(result.to_json_dict()), "plots": [str(p) for p in plots],
            "val_frames": len(val)}


def ap_rows(kitti_json: dict[str, Any]) -> list[list[Any]]:
    """Report rows (class, AP|R40 E/M/H, AP|R11 E/M/H) from the evaluator's JSON."""
    rows = []
    for name, cells in kitti_json["classes"].items():
        rows.append([name] + [cells[d]["ap_r40"] for d in ("easy", "moderate", "hard")]
                    + [cells[d]["ap_r11"] for d in ("easy", "moderate", "hard")])
    rows.append(["mAP", kitti_json["map_r40"], "", "", kitti_json["map_r11"], "", ""])
    return rows
