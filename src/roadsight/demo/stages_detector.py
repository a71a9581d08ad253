"""Demo stages for the still-image detector: train, evaluate, draw, export and check parity."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from roadsight.core.atomic import atomic_write_text
from roadsight.demo.stages_detection import ap_rows


def train_detector(folder: Path, kitti_root: Path, preset: str, steps: int,
                   seed: int) -> dict[str, Any]:
    """Train a detector preset on the synthetic train split (``steps`` 0: the preset's)."""
    import torch

    from roadsight.core.config import apply_overrides
    from roadsight.detect.config import load_detect_config
    from roadsight.detect.train import train

    torch.set_num_threads(2)
    overrides = [f"seed={seed}"] + ([f"loop.steps={steps}"] if steps else [])
    config = apply_overrides(load_detect_config(preset), overrides)
    result, config = train(config, kitti_root, folder / "run")
    checkpoint = result.best_path or result.last_path
    return {"preset": preset, "steps": result.step, "checkpoint": str(checkpoint),
            "backbone": config.model.backbone.name,
            "input_size": list(config.model.input_size), "metrics": result.last_metrics}


def evaluate_detector(folder: Path, kitti_root: Path, checkpoint: Path) -> dict[str, Any]:
    """KITTI table, PR curves, sample detections, speed; ONNX export with a parity check."""
    from roadsight.datasets.detection import DetectionFrames
    from roadsight.detect.draw import draw_detections, save_png
    from roadsight.detect.evaluate import Timing, evaluate_predictor
    from roadsight.detect.export import export_onnx
    from roadsight.detect.predictor import OnnxPredictor, load_predictor
    from roadsight.detect.profile import parameter_count, size_mb
    from roadsight.formats.kitti_object import KittiObjectRoot
    from roadsight.report.pr_curves import write_pr_curves

    predictor = load_predictor(checkpoint)
    width, height = predictor.input_size[1], predictor.input_size[0]
    split = "val" if KittiObjectRoot(kitti_root).split_path("val").exists() else "all"
    frames = DetectionFrames(kitti_root, predictor.classes, [width, height], split=split)
    timing = Timing()
    result, _ = evaluate_predictor(predictor, frames, progress=True, timing=timing)
    kitti_json = result.to_json_dict()
    atomic_write_text(folder / "kitti_eval.json", json.dumps(kitti_json, indent=1))
    plots = write_pr_curves(result, folder / "plots")

    samples = []
    for i in range(min(4, len(frames))):
        image = frames.image(i)
        drawn = draw_detections(image, predictor([image])[0], predictor.classes, 0.3)
        path = folder / "samples" / f"{frames.frame_ids[i]}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        save_png(path, drawn)
        samples.append(str(path))

    real = real_frames_eval(folder / "real", predictor)
    onnx_path = export_onnx(predictor.model, _model_config(checkpoint), folder / "model.onnx")
    onnx = OnnxPredictor(onnx_path)
    onnx_timing = Timing()
    onnx_result, _ = evaluate_predictor(onnx, frames, timing=onnx_timing)
    parity = _parity(predictor, onnx, [frames.image(i) for i in range(min(8, len(frames)))])
    return {
        "table": result.table(), "rows": ap_rows(kitti_json), "plots": [str(p) for p in plots],
        "samples": samples, "val_frames": len(frames), "input": f"{width}x{height}",
        "fps_torch": timing.summary()["fps"], "fps_onnx": onnx_timing.summary()["fps"],
        "onnx_map_r40": onnx_result.map_r40, "map_r40": result.map_r40,
        "parity": parity, "parameters_m": parameter_count(predictor.model) / 1e6,
        "size_mb": size_mb(predictor.model), "real": real,
    }


def real_kitti_roots() -> list[Path]:
    """Real labelled KITTI object roots to score the detector on: ``$ROADSIGHT_REAL_KITTI``
    (paths joined by ``os.pathsep``), else the project's shared samples next to the checkout
    (``../shared/data/kitti_object`` and ``kitti_object_val``); only those with labels."""
    import os

    listed = os.environ.get("ROADSIGHT_REAL_KITTI")
    shared = Path.cwd().parent / "shared" / "data"
    roots = ([Path(p) for p in listed.split(os.pathsep) if p] if listed is not None
             else [shared / "kitti_object", shared / "kitti_object_val"])
    return [root for root in roots if (root / "training" / "label_2").is_dir()]


def real_frames_eval(folder: Path, predictor) -> dict[str, Any] | None:
    """The detector on real KITTI frames (every frame of :func:`real_kitti_roots`, pooled
    into one evaluation), and one real frame drawn with its detections. None without any."""
    from roadsight.datasets.detection import DetectionFrames
    from roadsight.detect.draw import draw_detections, save_png
    from roadsight.detect.evaluate import predict_frames
    from roadsight.metrics.kitti_object import evaluate_arrays

    roots = real_kitti_roots()
    if not roots:
        return None
    width, height = predictor.input_size[1], predictor.input_size[0]
    gt, results, best = [], [], (-1, None, None)
    for root in roots:
        frames = DetectionFrames(root, predictor.classes, [width, height], split="all")
        rows = predict_frames(predictor, frames)
        for i, row in enumerate(rows):
            labels = frames.labels(i)
            gt.append(labels)
            results.append(row)
            cars = int((labels.type == "Car").sum())
            if cars > best[0]:  # the frame with the most cars shows the most
                best = (cars, frames, i)
    classes = tuple(c for c in predictor.classes if c in ("Car", "Pedestrian", "Cyclist"))
    result = evaluate_arrays(gt, results, classes=classes)
    kitti_json = result.to_json_dict()
    atomic_write_text(folder / "kitti_eval.json", json.dumps(kitti_json, indent=1))
    _, frames, i = best
    image = frames.image(i)
    sample = folder / f"real_{frames.frame_ids[i]}.png"
    sample.parent.mkdir(parents=True, exist_ok=True)
    save_png(sample, draw_detections(image, predictor([image])[0], predictor.classes, 0.3))
    return {"roots": [str(r) for r in roots], "frames": len(gt), "rows": ap_rows(kitti_json),
            "n_gt": {name: [cells[d]["n_gt"] for d in ("easy", "moderate", "hard")]
                     for name, cells in kitti_json["classes"].items()},
            "sample": str(sample)}


def _model_config(checkpoint: Path) -> dict[str, Any]:
    from roadsight.core.checkpoint import load_checkpoint
    from roadsight.core.config import config_to_dict
    from roadsight.detect.model import model_config_of

    return config_to_dict(model_config_of(load_checkpoint(checkpoint, "detect")["config"]))


def _parity(torch_predictor, onnx_predictor, images: list[np.ndarray]) -> dict[str, Any]:
    """Largest box and score difference between the two runtimes on the same images."""
    box_diff = score_diff = 0.0
    same_count = True
    for image in images:
        a, b = torch_predictor([image])[0], onnx_predictor([image])[0]
        if len(a["boxes"]) != len(b["boxes"]):
            same_count = False
            continue
        if len(a["boxes"]):
            box_diff = max(box_diff, float(np.abs(a["boxes"] - b["boxes"]).max()))
            score_diff = max(score_diff, float(np.abs(a["scores"] - b["scores"]).max()))
    return {"images": len(images), "same_detections": same_count,
            "max_box_diff_px": box_diff, "max_score_diff": score_diff}
