"""``roadsight eval kitti-object``: the official KITTI 2D object evaluation on result files."""

from __future__ import annotations

import json
from pathlib import Path

import click

from roadsight.cli.paths import OutputPath
from roadsight.core.atomic import atomic_write_text

HELP = """Score KITTI result files with the official 2D object protocol (the C++ devkit's
evaluate_object.cpp, rules current since 2017): AP|R40, KITTI's official number since
October 2019, and AP|R11, the 11-point AP of older papers, for Easy / Moderate / Hard.

\b
Frames: a frame that has ground truth but no result file is an image with no
detections; a result file for a frame that has no ground truth is an error. With
--split only the listed frames are evaluated (each must have ground truth).
A class is evaluated only if at least one of its detections has x1 >= 0; the mAP
averages the 3 difficulties of every requested class, a class not evaluated
counting 0.

\b
Tracking data (the document's per-frame AP, Tables 4.1/4.2): when --gt is a KITTI
tracking folder (label_02/SSSS.txt), every frame of the chosen sequences (--seqmap,
default all) is an image; --det then holds 18-field tracking result files SSSS.txt
(ids may be -1). Tracking truncation levels 0/1/2 are scored as 0.0/0.5/1.0 (level 1
counts only in Hard) and Person as Person_sitting; the output says so.
"""


def _classes(text: str) -> list[str]:
    return [name.strip() for name in text.split(",") if name.strip()]


@click.command(name="kitti-object", help=HELP)
@click.option("--gt", "gt_dir", required=True, type=click.Path(path_type=Path),
              help="Ground truth: a label_2 folder (15-field NNNNNN.txt files) or a KITTI "
                   "root holding training/label_2.")
@click.option("--det", "det_dir", required=True, type=click.Path(path_type=Path),
              help="Detections: a folder of 16-field KITTI result files (score last).")
@click.option("--split", "split_file", type=click.Path(path_type=Path), default=None,
              help="Evaluate only the frame ids listed in this file, one per line (e.g. "
                   "ImageSets/val.txt). Default: every label file.")
@click.option("--seqmap", "seqmap", type=click.Path(path_type=Path), default=None,
              help="Tracking data only: the sequences to evaluate and their frame counts "
                   "(e.g. evaluate_tracking.seqmap.val). Default: every label file.")
@click.option("--classes", default="Car,Pedestrian,Cyclist", show_default=True,
              help="Comma-separated classes to evaluate (the devkit's Car, Pedestrian, "
                   "Cyclist; case-insensitive).")
@click.option("--json", "json_path", type=OutputPath(dir_okay=False, path_type=Path), default=None,
              help="Also write the APs and 41-point precision / recall vectors as JSON.")
@click.option("--plots", "plots_dir", type=OutputPath(file_okay=False, path_type=Path),
              default=None,
              help="Also write one precision-recall PNG per evaluated class into this folder "
                   "(the three difficulties in each plot).")
@click.option("--legacy-devkit", "--devkit-2017", "legacy_devkit", is_flag=True,
              help="Use the devkit's pre-2017 rules instead: ground truth is too small when "
                   "its height is < (not <=) the minimum, and detections are not filtered by "
                   "height (25-39 px boxes are FPs in Easy). SqueezeDet's published numbers "
                   "used these rules.")
def command(gt_dir: Path, det_dir: Path, split_file: Path | None, seqmap: Path | None,
            classes: str, json_path: Path | None, plots_dir: Path | None,
            legacy_devkit: bool) -> None:
    from roadsight.core.errors import RoadsightError
    from roadsight.formats.kitti_object import read_split
    from roadsight.formats.kitti_tracking import CONVERSION_NOTE, KittiTrackingRoot
    from roadsight.metrics.kitti_object import evaluate_kitti_object, label_dir_of

    tracking = KittiTrackingRoot(gt_dir).label_dir.is_dir() and not (
        gt_dir.name == "label_2" or (gt_dir / "label_2").is_dir()
        or (gt_dir / "training" / "label_2").is_dir())
    if tracking:
        from roadsight.metrics.tracking import per_frame_ap

        if split_file is not None:
            raise RoadsightError("--split is for object data; choose tracking sequences with "
                                 "--seqmap")
        click.echo(CONVERSION_NOTE)
        result = per_frame_ap(gt_dir, det_dir, seqmap, _classes(classes), legacy_devkit)
    else:
        if seqmap is not None:
            raise RoadsightError(f"--seqmap is for tracking data, but {label_dir_of(gt_dir)} "
                                 "is object data")
        frames = read_split(split_file) if split_file is not None else None
        result = evaluate_kitti_object(gt_dir, det_dir, frames=frames,
                                       classes=_classes(classes), legacy_devkit=legacy_devkit)
    click.echo(result.table())
    if json_path is not None:
        atomic_write_text(json_path, json.dumps(result.to_json_dict(), indent=2) + "\n")
        click.echo(f"wrote {json_path}", err=True)
    if plots_dir is not None:
        from roadsight.report.pr_curves import write_pr_curves

        for path in write_pr_curves(result, plots_dir):
            click.echo(f"wrote {path}", err=True)
