"""``roadsight track``: run, compare, perturb and time the online trackers (numpy only)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import click
import numpy as np

from roadsight.cli.model_check import CheckedGroup, needs_task
from roadsight.cli.paths import OutputPath
from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import RoadsightError

TRACKER_CHOICE = click.Choice(["sort", "bytetrack"])


def _overrides(pairs: tuple[str, ...]) -> dict:
    from roadsight.core.config import parse_override

    return dict(parse_override(pair) for pair in pairs)


def _one_tracker(tracker: str | None, config: Path | None, pairs: tuple[str, ...] = ()):
    """The tracker a command runs: ``--tracker-config``'s, else ``--tracker`` (default ours),
    with ``--set`` pairs on top for every class; a name that contradicts the file is refused."""
    from roadsight.track.settings import TrackerSettings, load_tracker_settings

    if config is None:
        settings = TrackerSettings(tracker or "bytetrack")
    else:
        settings = load_tracker_settings(config)
        if tracker is not None and tracker != settings.tracker:
            raise RoadsightError(f"--tracker {tracker} contradicts {config}, which configures "
                                 f"{settings.tracker}; give one of the two")
    return settings.tracker, settings.with_settings(_overrides(pairs)).build(
        where=str(config) if config else "--set")


def _settings_by_tracker(names: list[str], configs: tuple[Path, ...]) -> dict:
    """``{tracker: TrackerSettings}`` from ``--tracker-config`` files, checked against names."""
    from roadsight.track.settings import load_tracker_settings

    found: dict = {}
    for path in configs:
        settings = load_tracker_settings(path)
        if settings.tracker not in names:
            raise RoadsightError(f"{path} configures {settings.tracker}, which --trackers "
                                 f"({','.join(names)}) does not run")
        if settings.tracker in found:
            raise RoadsightError(f"two --tracker-config files for {settings.tracker}: "
                                 f"{found[settings.tracker][0]} and {path}")
        found[settings.tracker] = (path, settings)
    return {name: settings for name, (_, settings) in found.items()}


# Shared by every command that scores against labels (eval, compare, fit).
GT_OPTION = click.option("--gt", "gt_dir", required=True, type=click.Path(path_type=Path),
                         help="KITTI tracking root (or its label_02 folder) with the ground "
                              "truth.")
TRACKER_CONFIG_HELP = ("A tracker settings file (YAML: tracker, settings, per-class thresholds), "
                       "e.g. written by `roadsight track fit`.")


@click.group(name="track", cls=CheckedGroup)
def group() -> None:
    """Online multi-object tracking by detection (SORT baseline and ours, ByteTrack-style)."""


@group.command(name="run")
@click.option("--det", "--detections", "det_dir", required=True, type=click.Path(path_type=Path),
              help="Folder of detection files SSSS.txt (KITTI tracking, 18 fields, ids -1).")
@click.option("--out", "out_dir", required=True, type=OutputPath(file_okay=False, path_type=Path),
              help="Folder to write the track files SSSS.txt (label_02 layout plus score).")
@click.option("--tracker", type=TRACKER_CHOICE, default=None,
              help="sort = the SORT baseline; bytetrack = ours (two-stage + recovery). "
                   "Default: the --tracker-config file's, else bytetrack.")
@click.option("--tracker-config", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help=TRACKER_CONFIG_HELP)
@click.option("--seqmap", type=click.Path(path_type=Path), default=None,
              help="Only these sequences, with frame counts checked (default: every file).")
@click.option("--set", "settings", multiple=True, metavar="KEY=VALUE",
              help="Override a tracker parameter for every class, e.g. --set high_score=0.6 "
                   "(repeatable).")
def run(det_dir: Path, out_dir: Path, tracker: str | None, tracker_config: Path | None,
        seqmap: Path | None, settings: tuple[str, ...]) -> None:
    """Track detection files into KITTI tracking result files."""
    from roadsight.track.runner import track_folder

    name, built = _one_tracker(tracker, tracker_config, settings)
    done = track_folder(det_dir, out_dir, built, seqmap)
    click.echo(f"{name}: wrote {len(done)} sequences to {out_dir}")


@group.command(name="eval")
@click.option("--det", "--detections", "det_dir", required=True, type=click.Path(path_type=Path),
              help="Folder of detection files SSSS.txt (18 fields, ids -1).")
@GT_OPTION
@click.option("--seqmap", required=True, type=click.Path(path_type=Path),
              help="Sequences to track and score ('SSSS empty 000000 NNNNNN').")
@click.option("--trackers", default="sort,bytetrack", show_default=True,
              help="Comma-separated trackers to compare on the same detections.")
@click.option("--classes", default="car,pedestrian", show_default=True,
              help="Classes to score (car, pedestrian).")
@click.option("--tracker-config", "tracker_configs", multiple=True,
              type=click.Path(path_type=Path, dir_okay=False),
              help=TRACKER_CONFIG_HELP + " One per tracker (repeatable); others run defaults.")
@click.option("--json", "json_path", type=OutputPath(dir_okay=False, path_type=Path), default=None,
              help="Write {tracker: TrackEval JSON} here.")
def evaluate(det_dir: Path, gt_dir: Path, seqmap: Path, trackers: str, classes: str,
             tracker_configs: tuple[Path, ...], json_path: Path | None) -> None:
    """Track the same detections with each tracker and print TrackEval scores side by side."""
    from roadsight.metrics.tracking import evaluate_kitti_tracking, parse_classes
    from roadsight.track.runner import track_folder
    from roadsight.track.settings import TrackerSettings

    names = list(dict.fromkeys(n.strip() for n in trackers.split(",") if n.strip()))
    if not names:
        raise RoadsightError(f"--trackers: no tracker named in {trackers!r} (sort, bytetrack)")
    configured = _settings_by_tracker(names, tracker_configs)
    # every name and file checked before work
    built = {name: configured.get(name, TrackerSettings(name)).build() for name in names}
    wanted = parse_classes(classes)
    report = {}
    with tempfile.TemporaryDirectory(prefix="roadsight-track-") as tmp:
        for name, tracker in built.items():
            out = Path(tmp) / name
            track_folder(det_dir, out, tracker, seqmap)
            result = evaluate_kitti_tracking(gt_dir, out, seqmap, classes=wanted)
            click.echo(f"== {name}\n{result.table()}")
            report[name] = result.to_json_dict()
    if json_path is not None:
        atomic_write_text(json_path, json.dumps(report, indent=2) + "\n")


@group.command(name="compare")
@click.option("--det-root", required=True, type=click.Path(path_type=Path, file_okay=False),
              help="Folder of detection folders: base/ and <variant>-s<seed>/ (as `roadsight "
                   "video compare` writes them under OUT/detections).")
@GT_OPTION
@click.option("--seqmap", required=True, type=click.Path(path_type=Path),
              help="Sequences to track and score ('SSSS empty 000000 NNNNNN').")
@click.option("--out", "out_dir", required=True, type=OutputPath(file_okay=False, path_type=Path),
              help="Writes OUT/<folder>/<tracker>/SSSS.txt tracks and OUT/compare.json.")
@click.option("--trackers", default="sort,bytetrack", show_default=True,
              help="Comma-separated trackers; the margin printed is last minus first.")
@click.option("--classes", default="car,pedestrian", show_default=True,
              help="Classes to score (car, pedestrian).")
@click.option("--tracker-config", "tracker_configs", multiple=True,
              type=click.Path(path_type=Path, dir_okay=False),
              help=TRACKER_CONFIG_HELP + " One per tracker (repeatable); others run defaults.")
@click.option("--fit-det-root", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Fit every tracker's per-class thresholds for each detection folder on the "
                   "same detector's detections of the training sequences, found here under "
                   "the folder's name (e.g. FIT/base/, FIT/D-s0/; `roadsight video predict "
                   "--split training_minus_val`). Needs --fit-seqmap.")
@click.option("--fit-seqmap", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="The training sequences to fit on (never the --seqmap ones).")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Grid points fitted at once, one process each (up to the idle cores).")
def compare(det_root: Path, gt_dir: Path, seqmap: Path, out_dir: Path, trackers: str,
            classes: str, tracker_configs: tuple[Path, ...], fit_det_root: Path | None,
            fit_seqmap: Path | None, workers: int) -> None:
    """Track every detector's output with every tracker: HOTA, MOTA, IDF1, IDSW mean ± std.

    One row per detection source (Base, each temporal variant over its seeds), tracker and
    class, then the HOTA margin of the last tracker over the first (ours - SORT). With
    --fit-det-root, each detector's thresholds are first fitted on training sequences
    (`track fit`, for every tracker alike); the chosen files land in OUT/<folder>/.
    """
    from roadsight.metrics.tracking import parse_classes
    from roadsight.track.compare import compare_trackers, format_rows

    names = [n.strip() for n in trackers.split(",") if n.strip()]
    configured = _settings_by_tracker(names, tracker_configs)
    if tracker_configs and fit_det_root is not None:
        raise RoadsightError("--tracker-config and --fit-det-root both choose the thresholds; "
                             "give one")
    if (fit_det_root is None) != (fit_seqmap is None):
        raise RoadsightError("--fit-det-root and --fit-seqmap go together")
    summary = compare_trackers(det_root, gt_dir, seqmap, out_dir, names,
                               parse_classes(classes), configured, fit_det_root, fit_seqmap,
                               workers)
    click.echo(format_rows(summary))
    atomic_write_text(out_dir / "compare.json", json.dumps(summary, indent=2) + "\n")
    click.echo(f"wrote {out_dir}/compare.json")


@group.command(name="fit")
@click.option("--det", "--detections", "det_dir", required=True, type=click.Path(path_type=Path),
              help="Detection files SSSS.txt of the sequences to fit on (18 fields, ids -1), "
                   "e.g. `roadsight video predict --split training_minus_val`.")
@GT_OPTION
@click.option("--seqmap", required=True, type=click.Path(path_type=Path),
              help="The fitting sequences: training ones, never those you report on.")
@click.option("--tracker", type=TRACKER_CHOICE, default="bytetrack", show_default=True,
              help="Which tracker's thresholds to fit.")
@click.option("--classes", default="car,pedestrian", show_default=True,
              help="Classes to fit thresholds for (car, pedestrian); others keep defaults.")
@click.option("--set", "settings", multiple=True, metavar="KEY=VALUE",
              help="A parameter held fixed for every class while fitting (repeatable).")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Grid points fitted at once, one process each (up to the idle cores).")
@click.option("--out", "out_path", required=True,
              type=OutputPath(dir_okay=False, path_type=Path),
              help="Settings file (YAML) to write: the chosen thresholds per class and every "
                   "grid point's HOTA; pass it to run / eval / compare / predict "
                   "--tracker-config.")
def fit(det_dir: Path, gt_dir: Path, seqmap: Path, tracker: str, classes: str,
        settings: tuple[str, ...], workers: int, out_path: Path) -> None:
    """Choose each class's score thresholds by HOTA on training sequences (grid search).

    A detector's scores differ by class (a focal-loss detector scores pedestrians lower than
    cars), so one threshold for all classes starves one of them. SORT's grid is its input
    threshold; ours' is the high-stage, low-stage and birth thresholds (0.1-0.9). A second
    stage then fits how many frames an unmatched track survives (SORT's max_age, ours'
    lost_buffer; the published value unless another scores higher), unless --set fixes it.
    Fit both trackers the same way before comparing them, and score them on sequences not
    used here.
    """
    from roadsight.core.config import save_config
    from roadsight.metrics.tracking import parse_classes
    from roadsight.track.fit import fit_thresholds, format_fit

    fitted = fit_thresholds(det_dir, gt_dir, seqmap, tracker, parse_classes(classes),
                            base=_overrides(settings), workers=workers)
    save_config(fitted, out_path)  # atomic: a half-written file never replaces a good one
    click.echo(format_fit(fitted))
    click.echo(f"wrote {out_path}")


@group.command(name="perturb")
@click.option("--gt", "gt_dir", required=True, type=click.Path(path_type=Path),
              help="KITTI tracking root (or its label_02 folder) to make detections from.")
@click.option("--out", "out_dir", required=True, type=OutputPath(file_okay=False, path_type=Path),
              help="Folder to write detection files SSSS.txt (18 fields, ids -1).")
@click.option("--seqmap", type=click.Path(path_type=Path), default=None,
              help="Only these sequences (default: every label file).")
@click.option("--drop", type=click.FloatRange(0, 1), default=0.2, show_default=True,
              help="Fraction of object-frames missed (half of them in bursts of 3-8 frames).")
@click.option("--jitter", type=click.FloatRange(min=0), default=0.05, show_default=True,
              help="Box noise as a fraction of the box size.")
@click.option("--false-positives", type=click.FloatRange(min=0), default=0.1,
              show_default=True,
              help="Extra false boxes as a fraction of the kept detections.")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
def perturb(gt_dir: Path, out_dir: Path, seqmap: Path | None, drop: float, jitter: float,
            false_positives: float, seed: int) -> None:
    """Make imperfect detections from labels (misses, jitter, false positives)."""
    from roadsight.formats.kitti_tracking import (
        KittiTrackingRoot,
        read_seqmap,
        read_tracking_labels,
        write_tracking_results,
    )
    from roadsight.track.perturb import PerturbConfig, perturb_sequence

    root = KittiTrackingRoot(gt_dir)
    label_dir = root.label_dir if root.label_dir.is_dir() else Path(gt_dir)
    names = ([e.name for e in read_seqmap(seqmap)] if seqmap is not None
             else sorted(p.stem for p in label_dir.glob("*.txt")))
    if not names:
        raise RoadsightError(f"no label files in {label_dir}")
    if out_dir.resolve() == label_dir.resolve():
        raise RoadsightError(f"{out_dir}: the output folder is the label folder; the "
                             "detections would overwrite the ground truth")
    config = PerturbConfig(drop_rate=drop, jitter=jitter, false_positive_rate=false_positives)
    for name in names:
        labels = read_tracking_labels(label_dir / f"{name}.txt")
        # Seeded by sequence name: a sequence gets the same detections in any selection.
        rng = np.random.default_rng([seed, *name.encode()])
        write_tracking_results(out_dir / f"{name}.txt", perturb_sequence(labels, config, rng))
    click.echo(f"wrote detections for {len(names)} sequences to {out_dir}")


@group.command(name="predict")
@click.option("--model", "model_path", required=True, type=click.Path(dir_okay=False),
              callback=needs_task("detect", "video"),
              help="Detector (detect) or temporal detector (video) checkpoint.")
@click.argument("source", type=click.Path(exists=True))
@click.option("--out", required=True, type=OutputPath(),
              help="annotated.mp4 (a video), annotated.gif, or a folder for numbered PNG "
                   "frames.")
@click.option("--tracker", type=TRACKER_CHOICE, default=None,
              help="Which tracker links the detections. Default: the --tracker-config "
                   "file's, else bytetrack (ours).")
@click.option("--tracker-config", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help=TRACKER_CONFIG_HELP)
@click.option("--trail", type=click.IntRange(min=0), default=15, show_default=True,
              help="How many past positions each track's trail shows.")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=10.0,
              show_default=True,
              help="Frame rate of the written video (KITTI: 10).")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda or auto.")
def predict(model_path: str, source: str, out: str, tracker: str | None,
            tracker_config: Path | None, trail: int, fps: float, device: str) -> None:
    """Detect and track SOURCE (a video file or a folder of frames), draw ids and trails."""
    import torch

    from roadsight.core.checkpoint import load_model
    from roadsight.core.device import resolve_device
    from roadsight.detect.predictor import to_input
    from roadsight.report.video import frames_target, write_frames
    from roadsight.track.annotate import TrackDrawer, read_frames, track_stream

    frames_target(out)  # a suffix we cannot write is refused before the model loads
    tracker, built = _one_tracker(tracker, tracker_config)
    chosen = resolve_device(device)
    model = load_model(model_path).to(chosen)
    detector = getattr(model, "detector", model)   # a video model wraps its detector
    if hasattr(model, "reset"):
        model.reset()
    size = tuple(detector.input_size)

    def detect(rgb: np.ndarray) -> dict[str, np.ndarray]:
        with torch.no_grad():
            found = model(to_input([rgb], size).to(chosen), original_sizes=[rgb.shape[:2]])[0]
        return {k: v.cpu().numpy() for k, v in found.items()}

    draw = TrackDrawer(trail)
    stream = track_stream(detect, read_frames(source), built, detector.classes)
    count = write_frames((draw(rgb, tracks) for rgb, tracks in stream), out, fps)
    click.echo(f"{count} frames tracked with {tracker}; wrote {out}")


@group.command(name="bench")
@click.option("--objects", type=click.IntRange(min=1), default=30, show_default=True,
              help="Objects per frame (KITTI busy scenes: 20-40).")
@click.option("--frames", type=click.IntRange(min=1), default=1000, show_default=True,
              help="Frames to track.")
def bench(objects: int, frames: int) -> None:
    """Association + filter update time per frame, SORT vs ours, on one core.

    Prints wall-clock and CPU-time rates: on a loaded machine the CPU-time one is the fair one.
    """
    from roadsight.track.bench import measure_tracker

    for name in ("sort", "bytetrack"):
        speed = measure_tracker(name, objects, frames)
        click.echo(f"{name:<10} {objects} objects: {speed.ms_per_frame:.3f} ms/frame, "
                   f"{speed.frames_per_second:.0f} frames/s wall, "
                   f"{speed.cpu_frames_per_second:.0f} frames/s CPU time")
