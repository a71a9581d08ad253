"""``roadsight detect``: anchors, train, val, predict, export (chapter 3's detector)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from roadsight.cli.detect_cv import cv, cv_ensemble, cv_table
from roadsight.cli.model_check import CheckedGroup, needs_task
from roadsight.cli.paths import OutputPath
from roadsight.core.errors import RoadsightError
from roadsight.core.resume import RESUME_HELP

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
PRESET_HELP = ("Preset name from configs/detect (e.g. squeezenet-v1, vgg16-3tap) or a YAML "
               "path.")


@click.group(context_settings=CONTEXT, cls=CheckedGroup)
def group() -> None:
    """Still-image detector (the document's chapter 3): backbone taps, k-means anchors, SSD-style
    head; train, evaluate with the official KITTI protocol, predict and export to ONNX."""


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise RoadsightError(f"--input-size {text!r}: expected WIDTHxHEIGHT, e.g. 1248x384") \
            from None
    return w, h


@group.command(context_settings=CONTEXT)
@click.option("--data", required=True, type=click.Path(file_okay=False),
              help="KITTI object root (DIR/training/label_2 or DIR/label_2).")
@click.option("--k", type=click.IntRange(min=1), default=9, show_default=True,
              help="Number of anchor shapes.")
@click.option("--distance", type=click.Choice(["iou", "euclidean"]), default="iou",
              show_default=True, help="k-means distance: 1 - IoU (YOLOv2) or Euclidean on (w, h).")
@click.option("--config", "preset", default="squeezenet-v1", show_default=True,
              help=PRESET_HELP + " Gives the classes and the input size.")
@click.option("--split", default="train", show_default=True,
              help="ImageSets split to use ('all' for every frame; 'all' is used if missing).")
@click.option("--save", type=OutputPath(dir_okay=False), default=None,
              help="Write the preset with these anchors to this YAML file.")
@click.option("--seed", default=0, show_default=True,
              help="Seed of the first k-means++ start (restart i uses seed + i).")
@click.option("--restarts", type=click.IntRange(min=1), default=1, show_default=True,
              help="k-means runs from different starts (seed, seed + 1, ...); the one with the "
                   "lowest mean distance is kept. Training uses one start, the run's seed.")
def anchors(data: str, k: int, distance: str, preset: str, split: str, save: str | None,
            seed: int, restarts: int) -> None:
    """k-means anchor shapes (w, h in network-input pixels) from the ground-truth boxes."""
    from roadsight.core.config import save_config
    from roadsight.datasets.detection import DetectionFrames
    from roadsight.detect.anchors import mean_best_iou
    from roadsight.detect.config import load_detect_config
    from roadsight.detect.train import kmeans_anchors
    from roadsight.formats.kitti_object import KittiObjectRoot

    config = load_detect_config(preset)
    chosen = split if KittiObjectRoot(data).split_path(split).exists() else "all"
    frames = DetectionFrames(data, config.model.classes, config.model.input_size, split=chosen)
    sizes, shapes = kmeans_anchors(frames, k, distance, seed, k_name="--k", restarts=restarts)
    w, h = config.model.input_size
    click.echo(f"# {k} anchors from {len(sizes)} boxes in {len(frames)} frames ({chosen}), "
               f"input {w}x{h}, distance {distance}; mean best IoU "
               f"{mean_best_iou(sizes, shapes):.3f}")
    click.echo("anchors: [" + ", ".join(f"[{a:.1f}, {b:.1f}]" for a, b in shapes) + "]")
    if save:
        model = dataclasses.replace(config.model, anchors=[[round(float(a), 1), round(float(b), 1)]
                                                           for a, b in shapes])
        save_config(dataclasses.replace(config, model=model), save)
        click.echo(f"wrote {save}")


@group.command(context_settings=CONTEXT)
@click.option("--config", "preset", default="squeezenet-v1", show_default=True,
              help=PRESET_HELP)
@click.option("--data", required=True, multiple=True, type=click.Path(file_okay=False),
              help="KITTI object root; trains on ImageSets/train.txt, validates on val.txt "
                   "(every frame for a missing split). Repeat it to train on several roots "
                   "(validation: the first).")
@click.option("--mix", default=None,
              help="Share of each --data root in every batch, e.g. 0.7,0.3 (default equal; "
                   "a preset's data.synthetic takes its share first).")
@click.option("--init", "init", default=None, type=click.Path(dir_okay=False),
              help="Start from a whole detector checkpoint (trunk and head; classes, anchors "
                   "and input size must match), with a fresh schedule, unlike --resume.")
@click.option("--steps", type=click.IntRange(min=1), default=None,
              help="Optimizer steps (default: the preset's loop.steps; the document's "
                   "presets 50000, synth-cpu-10m 600).")
@click.option("--batch-size", type=click.IntRange(min=1), default=None,
              help="Images per step (default: the preset's optim.batch_size; the "
                   "document's 20).")
@click.option("--lr", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Base learning rate (default: the preset's optim.lr; the document's "
                   "0.01).")
@click.option("--weights", default=None,
              help="Backbone start: imagenet (torchvision weights API), none, or a state-dict "
                   "PATH. Default: the preset's (imagenet in the document's presets, none in "
                   "synth-cpu-*).")
@click.option("--device", default="auto", show_default=True, help="cpu, cuda, cuda:1 or auto.")
@click.option("--name", default=None, help="Run name: the run goes to runs/detect/NAME "
                                           "(default: the preset's name).")
@click.option("--out", "run_dir", default=None, type=OutputPath(file_okay=False),
              help="Run folder (overrides --name).")
@click.option("--resume", is_flag=True, help=RESUME_HELP)
@click.option("--seed", type=int, default=None, help="Seed of data order, augmentation, init.")
@click.argument("overrides", nargs=-1)
def train(preset: str, data: tuple[str, ...], mix: str | None, init: str | None,
          steps: int | None, batch_size: int | None, lr: float | None, weights: str | None,
          device: str, name: str | None, run_dir: str | None, resume: bool, seed: int | None,
          overrides: tuple[str, ...]) -> None:
    """Train a detector; OVERRIDES are key=value config edits (e.g. model.input_size=[624,192]
    optim.warmup_steps=200 model.anchors=null)."""
    from roadsight.core.config import apply_overrides, load_config
    from roadsight.core.device import resolve_device
    from roadsight.detect.config import DetectConfig, load_detect_config, preset_path
    from roadsight.detect.train import train as run_training

    folder = Path(run_dir) if run_dir else Path("runs/detect") / (name or preset_path(preset).stem)
    saved = folder / "config.yaml"
    config = (load_config(DetectConfig, saved) if resume and saved.exists()
              else load_detect_config(preset))
    config = apply_overrides(config, list(overrides))
    if steps is not None:
        config = dataclasses.replace(config, loop=dataclasses.replace(config.loop, steps=steps))
    optim = config.optim
    optim = dataclasses.replace(optim,
                                batch_size=optim.batch_size if batch_size is None else batch_size,
                                lr=optim.lr if lr is None else lr)
    config = dataclasses.replace(config, optim=optim,
                                 seed=seed if seed is not None else config.seed)
    if mix is not None:
        try:
            shares = [float(v) for v in mix.split(",")]
        except ValueError:
            raise RoadsightError(f"--mix {mix!r}: expected comma-separated numbers, e.g. "
                                 f"0.7,0.3") from None
        config = dataclasses.replace(config, data=dataclasses.replace(config.data, mix=shares))
    if weights is not None:
        backbone = dataclasses.replace(config.model.backbone,
                                       weights=None if weights == "none" else weights)
        config = dataclasses.replace(config, model=dataclasses.replace(config.model,
                                                                       backbone=backbone))
    from roadsight.formats.kitti_object import KittiObjectRoot

    for root in data:
        kitti = KittiObjectRoot(root)
        for split in (config.data.train_split, config.data.val_split)[:2 if root == data[0]
                                                                       else 1]:
            if not kitti.split_path(split).exists():
                click.echo(f"note: {kitti.split_path(split)} not found: using every frame "
                           f"for {split}", err=True)
    result, _ = run_training(config, list(data), folder, resume=resume, init=init,
                             device=str(resolve_device(device)))
    click.echo(f"run: {folder}  step {result.step}  last: {result.last_path}"
               + (f"  best: {result.best_path}" if result.best_path else ""))
    for key, value in result.last_metrics.items():
        click.echo(f"  {key}: {value:.2f}")


@group.command(context_settings=CONTEXT)
@click.option("--model", "model_paths", required=True, multiple=True,
              type=click.Path(dir_okay=False), callback=needs_task("detect", onnx=True),
              help="Detector checkpoint (.pt) or ONNX export (.onnx). Repeat it to evaluate "
                   "an ensemble of checkpoints (their boxes merged by one NMS and vote).")
@click.option("--data", required=True, type=click.Path(file_okay=False),
              help="KITTI object root with labels.")
@click.option("--split", default="val", show_default=True,
              help="ImageSets split ('all' for every frame; 'all' is used if missing).")
@click.option("--limit", type=click.IntRange(min=0), default=0, show_default=True,
              help="Only the first N frames (0: all).")
@click.option("--out", default=None, type=OutputPath(file_okay=False),
              help="Also write the KITTI result files to OUT/data/, the error gallery "
                   "(false positives, misses, poor localization, confusions) to OUT/gallery/ "
                   "and the metrics, speed and model size to OUT/val.json.")
@click.option("--device", default="cpu", show_default=True,
              help="cpu, cuda, cuda:1 or auto (a .pt model; an .onnx one runs on the CPU).")
def val(model_paths: tuple[str, ...], data: str, split: str, limit: int, out: str | None,
        device: str) -> None:
    """Official KITTI 2D evaluation (AP|R40, AP|R11) of a model, with speed (preprocess,
    inference, postprocess per image) and, for a .pt model, its size."""
    from roadsight.core.device import resolve_device
    from roadsight.datasets.detection import DetectionFrames
    from roadsight.detect.evaluate import Timing, evaluate_predictor, speed_line, write_val_json
    from roadsight.detect.predictor import EnsemblePredictor, TorchPredictor, load_predictors
    from roadsight.detect.profile import gflops, parameter_count, size_mb
    from roadsight.formats.kitti_object import KittiObjectRoot, write_results

    predictor = load_predictors(model_paths, str(resolve_device(device)))
    model_name = " + ".join(model_paths)
    chosen = split if KittiObjectRoot(data).split_path(split).exists() else "all"
    if chosen != split:
        click.echo(f"note: {KittiObjectRoot(data).split_path(split)} not found: evaluating "
                   "every frame", err=True)
    w, h = predictor.input_size[1], predictor.input_size[0]
    frames = DetectionFrames(data, predictor.classes, [w, h], split=chosen)
    timing = Timing()
    result, rows = evaluate_predictor(predictor, frames, limit, progress=True, timing=timing)
    click.echo(f"{len(rows)} frames of {data} ({chosen}), model {model_name}, input {w}x{h}")
    click.echo(result.table())
    speed = timing.summary()
    click.echo(speed_line(speed, predictor.input_size))
    size = None
    members = (predictor.members if isinstance(predictor, EnsemblePredictor) else
               [predictor] if isinstance(predictor, TorchPredictor) else [])
    if members:  # an ensemble costs the sum of its models
        models = [member.model for member in members]
        size = {"parameters": sum(parameter_count(m) for m in models),
                "gflops": sum(gflops(m) for m in models),
                "size_mb": sum(size_mb(m) for m in models)}
        click.echo(f"model: {size['parameters'] / 1e6:.2f} M parameters, "
                   f"{size['gflops']:.1f} GFLOPs, {size['size_mb']:.1f} MB")
    if out:
        from roadsight.detect.gallery import gallery_thresholds, write_gallery

        for i, labels in enumerate(rows):
            write_results(Path(out) / "data" / f"{frames.frame_ids[i]}.txt", labels)
        gt = [frames.labels(i) for i in range(len(rows))]
        thresholds = gallery_thresholds(result, predictor.classes, gt)
        counts = write_gallery(Path(out) / "gallery", gt, rows, frames.image, thresholds)
        for name, kinds in counts.items():
            click.echo(f"errors {name} (score >= {thresholds[name]:.2f}): "
                       + ", ".join(f"{kind} {n}" for kind, n in kinds.items()))
        write_val_json(Path(out) / "val.json", result, speed, model=model_name, data=data,
                       split=chosen, frames=len(rows), input=f"{w}x{h}", model_size=size)
        click.echo(f"wrote {out}/data, {out}/gallery and {out}/val.json")


@group.command(context_settings=CONTEXT)
@click.option("--model", "model_paths", required=True, multiple=True,
              type=click.Path(dir_okay=False), callback=needs_task("detect", onnx=True),
              help="Detector checkpoint (.pt) or ONNX export (.onnx). Repeat it to run an "
                   "ensemble of checkpoints (their boxes merged by one NMS and vote).")
@click.argument("source", type=click.Path())
@click.option("--out", default="runs/detect/predict", show_default=True,
              type=OutputPath(file_okay=False),
              help="Writes OUT/data/*.txt (KITTI results) and the drawn frames: OUT/images/*.png "
                   "for images, OUT/<name>.mp4 for a video.")
@click.option("--video", type=OutputPath(dir_okay=False), default=None,
              help="Write the drawn frames as this .mp4 (a folder of frames: in name order, "
                   "besides OUT/images; a video SOURCE: instead of OUT/<name>.mp4).")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Frame rate of the written video (default: the source video's own, else "
                   "10).")
@click.option("--draw-score", type=click.FloatRange(0, 1), default=0.3, show_default=True,
              help="Draw only boxes at or above this score (all are written to data/).")
@click.option("--device", default="cpu", show_default=True,
              help="cpu, cuda, cuda:1 or auto (a .pt model; an .onnx one runs on the CPU).")
def predict(model_paths: tuple[str, ...], source: str, out: str, video: str | None,
            fps: float | None, draw_score: float, device: str) -> None:
    """Detect objects in SOURCE: an image, a folder of images, a KITTI root or a video file
    (.mp4, .avi, .mov, .mkv)."""
    from roadsight.core.device import resolve_device
    from roadsight.detect.predict import predict_source
    from roadsight.detect.predictor import load_predictors

    predictor = load_predictors(model_paths, str(resolve_device(device)))
    run = predict_source(predictor, source, out, draw_score, video=video, fps=fps)
    click.echo(f"{run.frames} {run.unit}, {run.boxes} boxes with score >= {draw_score}; wrote "
               + " and ".join(str(path) for path in run.outputs))


@group.command(context_settings=CONTEXT)
@click.option("--model", "model_path", required=True, type=click.Path(dir_okay=False),
              callback=needs_task("detect"), help="Detector checkpoint (.pt) to export.")
@click.option("--format", "fmt", type=click.Choice(["onnx"]), default="onnx", show_default=True,
              help="Export format.")
@click.option("--out", required=True, type=OutputPath(dir_okay=False),
              help="The .onnx file to write: the INT8 model with --int8, else the fp32 one.")
@click.option("--opset", type=click.IntRange(10, 23), default=17, show_default=True,
              help="ONNX opset version: 10 (the anchor grid's Range) to 23 (torch's newest); "
                   "13 or more with --int8 (per-channel weights).")
@click.option("--int8", is_flag=True, help="Write a static INT8 model (needs --calib) to OUT "
                                          "instead of the fp32 one (its intermediate stays in "
                                          "a temporary folder).")
@click.option("--calib", type=click.Path(file_okay=False), default=None,
              help="KITTI root or image folder whose frames calibrate the INT8 ranges.")
@click.option("--calib-frames", type=click.IntRange(min=1), default=64, show_default=True,
              help="Number of calibration frames, spread over the folder (measured on a "
                   "one-tap 1248x384 synth-cpu-2h model, Car Moderate vs fp32: 16 frames "
                   "-0.99 AP, 64 frames +0.01).")
def export(model_path: str, fmt: str, out: str, opset: int, int8: bool, calib: str | None,
           calib_frames: int) -> None:
    """Export to ONNX: input B×3×H×W float in [0, 1] at the trained size (dynamic batch);
    decoding in the graph, NMS outside (roadsight runs it; see detect/export.py). Every input
    is checked before anything is written; on failure OUT is not created."""
    import tempfile

    from roadsight.core.checkpoint import load_checkpoint, load_model
    from roadsight.core.config import config_to_dict
    from roadsight.detect.export import export_onnx, quantize_int8
    from roadsight.detect.model import model_config_of
    from roadsight.detect.predict import image_sources, read_any_image

    if Path(out).suffix.lower() != ".onnx":
        raise RoadsightError(f"--out {out}: name an .onnx file (detect val and predict tell "
                             "an ONNX model by its suffix)")
    if int8 and not calib:
        raise RoadsightError("--int8 needs --calib DATA_DIR (frames to calibrate on)")
    if int8 and opset < 13:
        raise RoadsightError(f"--int8 needs --opset 13 or more (per-channel INT8 weights), "
                             f"not {opset}")
    if calib and not int8:
        raise RoadsightError("--calib is only used with --int8")
    frames = []
    if int8:
        # Spread over the folder, not its first frames: one drive's first seconds are not
        # representative of the ranges the rest needs.
        sources = image_sources(calib)
        frames = [read_any_image(p)
                  for p in sources[::max(1, len(sources) // calib_frames)][:calib_frames]]
    model = load_model(model_path, task="detect")
    config = config_to_dict(model_config_of(load_checkpoint(model_path, "detect")["config"]))
    if not int8:
        export_onnx(model, config, out, opset)
        click.echo(f"wrote {out} ({fmt} fp32, opset {opset})")
        return
    with tempfile.TemporaryDirectory(prefix="roadsight-export-") as tmp:
        fp32 = export_onnx(model, config, Path(tmp) / "fp32.onnx", opset)
        quantize_int8(fp32, out, frames, model.input_size)
    click.echo(f"wrote {out} ({fmt} static INT8, opset {opset}, {len(frames)} calibration "
               f"frames)")


group.add_command(cv)
group.add_command(cv_table)
group.add_command(cv_ensemble)
