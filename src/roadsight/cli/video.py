"""``roadsight video``: the chapter-4 temporal detector — train, val, compare, predict."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from roadsight.cli.paths import OutputPath

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


@click.group(context_settings=CONTEXT)
def group() -> None:
    """Temporal detection on top of a frozen detector: LSTM variants D / F / FD (chapter 4)
    and an LSTM-SSD-style ConvLSTM; per-frame AP on tracking sequences."""


@group.command(context_settings=CONTEXT)
@click.option("--detector", "detector_path", required=True, type=click.Path(dir_okay=False),
              help="Trained detector checkpoint (roadsight detect train); it stays frozen.")
@click.option("--data", required=True, type=click.Path(file_okay=False),
              help="KITTI tracking root with image_02/, label_02/ and the split seqmaps "
                   "evaluate_tracking.seqmap.{training_minus_val,val}.")
@click.option("--config", "preset", default="fd", show_default=True,
              help="Preset from configs/video (d, f, fd, convlstm) or a YAML path.")
@click.option("--steps", type=click.IntRange(min=1), default=None,
              help="Optimizer steps (default: the preset's; 600 in every packaged preset).")
@click.option("--device", default="auto", show_default=True, help="cpu, cuda or auto.")
@click.option("--name", default=None, help="Run goes to runs/video/NAME (default: preset).")
@click.option("--out", "run_dir", default=None, type=OutputPath(file_okay=False),
              help="Run folder (overrides --name).")
@click.option("--resume", is_flag=True, help="Continue the run in the run folder exactly.")
@click.argument("overrides", nargs=-1)
def train(detector_path: str, data: str, preset: str, steps: int | None, device: str,
          name: str | None, run_dir: str | None, resume: bool,
          overrides: tuple[str, ...]) -> None:
    """Train the temporal part on clips; OVERRIDES are key=value edits (data.clip_length=4)."""
    from roadsight.core.config import apply_overrides
    from roadsight.core.device import resolve_device
    from roadsight.video.config import load_video_config
    from roadsight.video.train import train as run_training

    config = apply_overrides(load_video_config(preset), list(overrides))
    if steps is not None:
        config = dataclasses.replace(config, loop=dataclasses.replace(config.loop, steps=steps))
    folder = Path(run_dir) if run_dir else Path("runs/video") / (name or Path(preset).stem)
    result, _ = run_training(config, detector_path, data, folder, resume=resume,
                             device=str(resolve_device(device)))
    click.echo(f"run: {folder}  step {result.step}  last: {result.last_path}")
    for key, value in result.last_metrics.items():
        click.echo(f"  {key}: {value:.2f}")


@group.command(context_settings=CONTEXT)
@click.option("--detector", "detector_path", required=True, type=click.Path(dir_okay=False),
              help="The frozen detector: scored alone as the Base row.")
@click.option("--model", "models", multiple=True, type=click.Path(dir_okay=False),
              help="Video checkpoint(s) to score beside Base (repeatable), named by variant.")
@click.option("--data", required=True, type=click.Path(file_okay=False),
              help="KITTI tracking root with images and labels.")
@click.option("--split", default="val", show_default=True,
              help="Seqmap split: ROOT/evaluate_tracking.seqmap.<split>.")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda or auto.")
def val(detector_path: str, models: tuple[str, ...], data: str, split: str,
        device: str) -> None:
    """Table 4.1-style rows: per-frame AP (E/M/H per class), mAP and FPS, Base first."""
    from roadsight.core.checkpoint import load_model
    from roadsight.core.device import resolve_device
    from roadsight.formats.kitti_tracking import CONVERSION_NOTE, KittiTrackingRoot
    from roadsight.video.evaluate import evaluate_stream, stream_sequences, table_rows
    from roadsight.video.model import TemporalDetector, VideoModelConfig
    from roadsight.video.train import load_frozen_detector, split_sequences

    chosen = str(resolve_device(device))
    sequences = split_sequences(data, split)
    detector, _ = load_frozen_detector(detector_path)
    candidates = {"Base": TemporalDetector(detector, VideoModelConfig(variant="base"))}
    for path in models:
        model = load_model(path, task="video")
        candidates[f"{model.config.variant}"] = model
    rows = {}
    for name, model in candidates.items():
        stream = stream_sequences(model, data, list(sequences), chosen, sequences, progress=True)
        rows[name] = (evaluate_stream(stream, model.detector.classes), stream.fps)
    seqmap = KittiTrackingRoot(data).seqmap_path(split)
    click.echo(f"per-frame AP|R40 on {sum(sequences.values())} frames of {len(sequences)} "
               f"sequences ({seqmap}); {CONVERSION_NOTE}")
    click.echo(table_rows(rows))


@group.command(context_settings=CONTEXT)
@click.option("--detector", "detector_path", required=True, type=click.Path(dir_okay=False),
              help="The frozen detector every variant is built on (and the Base row).")
@click.option("--data", required=True, type=click.Path(file_okay=False),
              help="KITTI tracking root with images, labels and the split seqmaps.")
@click.option("--variants", default="D,F,FD,convlstm", show_default=True,
              help="Comma-separated temporal variants to train (Base is always scored).")
@click.option("--seeds", default="0,1,2", show_default=True,
              help="Comma-separated seeds: each variant is trained once per seed.")
@click.option("--steps", type=click.IntRange(min=1), default=None,
              help="Optimizer steps per run, the same for every variant (default: the "
                   "presets' loop.steps, 600).")
@click.option("--out", required=True, type=OutputPath(file_okay=False),
              help="Writes OUT/runs/<variant>-s<seed>/, OUT/detections/... (input of "
                   "`roadsight track compare`) and OUT/compare.json.")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda or auto.")
@click.argument("overrides", nargs=-1)
def compare(detector_path: str, data: str, variants: str, seeds: str, steps: int | None,
            out: str, device: str, overrides: tuple[str, ...]) -> None:
    """Table 4.1 over seeds: train every variant with the same budget, mean ± std per cell.

    Each variant's mAP gain over Base is set against its own seed-to-seed spread, and the
    ground-truth count of every cell is printed (AP|R40 is capped for cells of <= 40 objects).
    OVERRIDES are key=value edits applied to every variant (data.clip_length=4).
    """
    from roadsight.core.device import resolve_device
    from roadsight.video.compare import compare_variants, format_table

    try:
        seed_list = [int(s) for s in seeds.split(",") if s.strip()]
    except ValueError as problem:
        raise click.BadParameter(f"expected comma-separated integers, got {seeds!r}",
                                 param_hint="--seeds") from problem
    names = [v.strip() for v in variants.split(",") if v.strip()]
    summary = compare_variants(detector_path, data, out, names, seed_list, steps,
                               list(overrides), str(resolve_device(device)))
    click.echo(f"per-frame AP|R40 on val sequences {' '.join(summary['val_sequences'])}, "
               f"{summary['steps']} steps per run, seeds {summary['seeds']}")
    click.echo(format_table(summary))
    click.echo(f"order by mAP: {' > '.join(summary['order_by_map'])}")
    if summary["cells_under_41_objects"]:
        click.echo("cells with <= 40 objects (AP|R40 capped): "
                   + ", ".join(summary["cells_under_41_objects"]))
    click.echo(f"wrote {out}/compare.json; track the detections with `roadsight track compare "
               f"--det-root {out}/detections --gt {data} --seqmap ...`")


@group.command(context_settings=CONTEXT)
@click.option("--model", "model_path", required=True, type=click.Path(dir_okay=False),
              help="Video checkpoint, or a detector checkpoint (then: Base).")
@click.option("--data", required=True, type=click.Path(file_okay=False),
              help="KITTI tracking root with image_02/.")
@click.option("--split", default="val", show_default=True,
              help="Seqmap split naming the sequences to run.")
@click.option("--out", required=True, type=OutputPath(file_okay=False),
              help="Writes OUT/SSSS.txt detections (KITTI tracking results, ids -1), ready for "
                   "`roadsight track run --det OUT`.")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda or auto.")
def predict(model_path: str, data: str, split: str, out: str, device: str) -> None:
    """Run the temporal detector online over sequences and write per-frame detections."""
    from roadsight.core.checkpoint import load_checkpoint, load_model
    from roadsight.core.device import resolve_device
    from roadsight.video.model import TemporalDetector, VideoModelConfig
    from roadsight.video.predict import write_stream
    from roadsight.video.train import load_frozen_detector, split_sequences

    sequences = split_sequences(data, split)
    if load_checkpoint(model_path)["task"] == "detect":
        detector, _ = load_frozen_detector(model_path)
        model = TemporalDetector(detector, VideoModelConfig(variant="base"))
    else:
        model = load_model(model_path, task="video")
    written = write_stream(model, data, sequences, out, str(resolve_device(device)))
    click.echo(f"wrote detections of {len(written)} sequences to {out}")
