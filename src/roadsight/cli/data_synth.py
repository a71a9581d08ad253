"""``roadsight data synth {object,tracking,steering}`` and ``roadsight data preview``."""

from __future__ import annotations

from pathlib import Path

import click

from roadsight.cli.paths import OutputPath

_OUT = OutputPath(file_okay=False, path_type=Path)
_SEED_HELP = "Random seed: the same seed and options always give the same files."
_WORKERS_HELP = "Worker processes (the output does not depend on it, only the speed)."
# Counts and sizes are checked by click, before any file is written.
_COUNT = click.IntRange(min=1)


@click.group("synth")
def synth() -> None:
    """Generate data in the real file formats from the procedural driving world."""


@synth.command("object")
@click.option("--out", type=_OUT, required=True,
              help="Folder to write: OUT/training/{image_2,label_2,calib} and "
                   "OUT/ImageSets/{train,val}.txt (70/30).")
@click.option("--frames", type=_COUNT, default=100, show_default=True,
              help="Number of frames (each one a new street).")
@click.option("--seed", type=int, default=0, show_default=True, help=_SEED_HELP)
@click.option("--workers", type=_COUNT, default=1, show_default=True, help=_WORKERS_HELP)
@click.option("--width", type=_COUNT, default=None,
              help="Image width in pixels (default KITTI's 1242; the principal point scales).")
@click.option("--height", type=_COUNT, default=None,
              help="Image height in pixels (default KITTI's 375).")
@click.option("--focal", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Focal length in pixels (default KITTI's 721.5, scaled with --width).")
@click.option("--randomize", type=click.IntRange(0, 3), default=0, show_default=True,
              help="Domain randomisation level: 0 none (the plain look), 1 sensor (exposure, "
                   "white balance, blur, noise, JPEG), 2 also random colours, light, textures, "
                   "camera height and pitch, 3 also distractor clutter.")
@click.option("--car-look", type=click.Choice(["plain", "detailed"]), default="plain",
              show_default=True,
              help="Cars as before (plain), or detailed: glossy paint, wheel arches and rims, "
                   "bumpers, plates, lights, dark underbody and contact shadow. Same streets, "
                   "same labels.")
def object_command(out: Path, frames: int, seed: int, workers: int, width: int | None,
                   height: int | None, focal: float | None, randomize: int,
                   car_look: str) -> None:
    """KITTI object benchmark layout: images, 15-field labels, calib files, split files."""
    from roadsight.synth.camera import Camera
    from roadsight.synth.object_set import write_object_set

    camera = Camera.kitti(width, height, focal)
    write_object_set(out, frames, seed, camera, workers, randomize, car_look)
    click.echo(f"wrote {frames} frames ({camera.width}x{camera.height}) -> {out}")


@synth.command("tracking")
@click.option("--out", type=_OUT, required=True,
              help="Folder to write: OUT/training/{image_02/SSSS,label_02/SSSS.txt} and the "
                   "seqmaps evaluate_tracking.seqmap.{training_minus_val,val}.")
@click.option("--sequences", type=_COUNT, default=4, show_default=True,
              help="Number of sequences (each a drive along its own street).")
@click.option("--frames", type=_COUNT, default=100, show_default=True,
              help="Frames per sequence (10 frames per second, as KITTI).")
@click.option("--seed", type=int, default=0, show_default=True, help=_SEED_HELP)
@click.option("--workers", type=_COUNT, default=1, show_default=True, help=_WORKERS_HELP)
@click.option("--width", type=_COUNT, default=None, help="Image width in pixels (default 1242).")
@click.option("--height", type=_COUNT, default=None, help="Image height in pixels (default 375).")
@click.option("--val-sequences", type=_COUNT, default=None,
              help="How many of the last sequences form the val split (default: a quarter). "
                   "Per-frame AP|R40 is capped for cells of <= 40 objects, so a val split for "
                   "Table 4.1 needs enough frames.")
def tracking_command(out: Path, sequences: int, frames: int, seed: int, workers: int,
                     width: int | None, height: int | None, val_sequences: int | None) -> None:
    """KITTI tracking layout: image sequences, 17-field labels with track ids, seqmaps."""
    from roadsight.synth.camera import Camera
    from roadsight.synth.tracking_set import write_tracking_set

    split = write_tracking_set(out, sequences, frames, seed, Camera.kitti(width, height),
                               workers, val_sequences)
    click.echo(f"wrote {sequences} sequences x {frames} frames -> {out} "
               f"(val: {', '.join(split['val']) or 'none'})")


@synth.command("steering")
@click.option("--out", type=_OUT, required=True,
              help="Folder to write: OUT/driving_log.csv and OUT/IMG/{center,left,right}_*.jpg.")
@click.option("--frames", type=_COUNT, default=1000, show_default=True,
              help="Number of log rows (one per 0.1 s of driving).")
@click.option("--seed", type=int, default=0, show_default=True, help=_SEED_HELP)
@click.option("--workers", type=_COUNT, default=1, show_default=True, help=_WORKERS_HELP)
def steering_command(out: Path, frames: int, seed: int, workers: int) -> None:
    """Udacity simulator recording: 320x160 centre/left/right JPEGs and driving_log.csv."""
    from roadsight.synth.steering_set import write_steering_set

    write_steering_set(out, frames, seed, workers)
    click.echo(f"wrote {frames} rows -> {out / 'driving_log.csv'}")


@click.command("preview")
@click.argument("root", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", type=OutputPath(dir_okay=False, path_type=Path,
                                       suffixes=(".png", ".jpg", ".jpeg")),
              required=True, help="PNG (or JPEG: .jpg) file to write the contact sheet to.")
@click.option("--frames", type=_COUNT, default=12, show_default=True,
              help="Number of frames on the sheet, spread evenly over the data set.")
@click.option("--results", type=click.Path(exists=True, file_okay=False, path_type=Path),
              default=None,
              help="Folder of KITTI result files for ROOT's frames (e.g. `detect cv`'s OUT/data "
                   "or `detect val --out`'s OUT/data): draw the detections, with their scores, "
                   "over the labels in thin white. Object roots only.")
@click.option("--min-score", type=click.FloatRange(0, 1), default=0.5, show_default=True,
              help="With --results: draw only detections scoring at least this.")
def preview(root: Path, out: Path, frames: int, results: Path | None, min_score: float) -> None:
    """Draw a contact sheet of ROOT: frames with boxes, or steering values.

    ROOT is a KITTI object root, a KITTI tracking root or a Udacity recording folder.
    Box colours are per class; DontCare regions are hatched.
    """
    from roadsight.report.contact_sheet import contact_sheet

    click.echo(f"wrote {contact_sheet(root, out, frames, results=results, min_score=min_score)}")
