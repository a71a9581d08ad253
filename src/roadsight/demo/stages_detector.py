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
        "size_mb": size_mb(predictor.model),
    }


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
