"""``roadsight eval kitti-tracking``: TrackEval's KITTI 2D protocol on result files."""

from __future__ import annotations

import json
from pathlib import Path

import click

from roadsight.cli.paths import OutputPath
from roadsight.core.atomic import atomic_write_text
from roadsight.metrics.tracking import evaluate_kitti_tracking, parse_classes


@click.command(name="kitti-tracking")
@click.option("--gt", "gt_dir", required=True, type=click.Path(path_type=Path),
              help="Ground truth: a KITTI tracking root (holding training/label_02 or label_02)"
                   " or the label_02 folder itself.")
@click.option("--res", "res_dir", required=True, type=click.Path(path_type=Path),
              help="Tracker output: one 18-field SSSS.txt per sequence (track ids >= 0).")
@click.option("--seqmap", required=True, type=click.Path(path_type=Path),
              help="Sequences to score, rows 'SSSS empty 000000 NNNNNN' (NNNNNN = frame count).")
@click.option("--classes", default="car,pedestrian", show_default=True,
              help="Comma-separated classes to score (KITTI tracking has car and pedestrian).")
@click.option("--json", "json_path", type=OutputPath(dir_okay=False, path_type=Path), default=None,
              help="Also write the numbers as JSON here (protocol + per-class metrics).")
def command(gt_dir: Path, res_dir: Path, seqmap: Path, classes: str,
            json_path: Path | None) -> None:
    """Score tracks with HOTA / DetA / AssA / LocA, CLEAR MOT and IDF1 (TrackEval 1.3.0).

    HOTA family = mean over the 19 IoU thresholds, in percent, as TrackEval prints them.
    """
    result = evaluate_kitti_tracking(gt_dir, res_dir, seqmap, classes=parse_classes(classes))
    click.echo(result.table())
    if json_path is not None:
        atomic_write_text(json_path, json.dumps(result.to_json_dict(), indent=2) + "\n")
        click.echo(f"wrote {json_path}", err=True)
