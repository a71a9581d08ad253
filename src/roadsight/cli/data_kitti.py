"""``roadsight data split`` and ``roadsight data check``: KITTI object roots."""

from __future__ import annotations

import json
from pathlib import Path

import click

from roadsight.cli.paths import OutputPath
from roadsight.core.atomic import atomic_write_text
from roadsight.formats.kitti_object import KittiObjectRoot, random_split, read_split, write_split
from roadsight.formats.kitti_object_stats import DIFFICULTIES, LEVELS, object_statistics

_ROOT_HELP = ("KITTI object root: a folder holding training/{image_2,label_2,calib}, or the "
              "training folder itself.")
_ROOT = click.Path(exists=True, file_okay=False, path_type=Path)


@click.command("split")
@click.option("--root", type=_ROOT, required=True, help=_ROOT_HELP)
@click.option("--val-fraction", type=click.FloatRange(0, 1, min_open=True, max_open=True),
              default=0.3, show_default=True,
              help="Share of the frames that go to the validation split (the source "
                   "document's 70/30 split is the default).")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Random seed: the same frames and seed always give the same split.")
def split(root: Path, val_fraction: float, seed: int) -> None:
    """Write a random train/val split to ROOT/ImageSets/{train,val}.txt.

    The frames are the images in image_2; both files list one frame id per line, sorted.
    Existing split files are replaced.
    """
    kitti = KittiObjectRoot(root)
    train, val = random_split(kitti.frame_ids(), val_fraction, seed)
    for name, ids in (("train", train), ("val", val)):
        write_split(kitti.split_path(name), ids)
        click.echo(f"{name}: {len(ids)} frames -> {kitti.split_path(name)}")


@click.command("check")
@click.option("--root", type=_ROOT, required=True, help=_ROOT_HELP)
@click.option("--split", "split_file", type=click.Path(exists=True, dir_okay=False,
              path_type=Path), default=None,
              help="Check only the frames listed in this split file (e.g. ImageSets/val.txt).")
@click.option("--json", "json_out", type=OutputPath(dir_okay=False, path_type=Path),
              default=None, help="Also write the statistics to this JSON file.")
def check(root: Path, split_file: Path | None, json_out: Path | None) -> None:
    """Validate a KITTI object data set and print what it contains.

    Every label file must parse, every image must exist and decode, every calibration file
    must parse, and (without --split) no label or calibration file may lack its image. The
    first problem stops the check with 'path:line: why' and exit code 2.

    Difficulties use the official devkit's rules: Easy / Moderate / Hard need a box height
    above 40 / 25 / 25 px, occlusion at most 0 / 1 / 2 and truncation at most
    0.15 / 0.30 / 0.50; each object is listed under the easiest one it passes.
    """
    frames = read_split(split_file) if split_file is not None else None
    stats = object_statistics(root, frames, verify=True, progress=True)
    click.echo(format_statistics(stats))
    if json_out is not None:
        atomic_write_text(json_out, json.dumps(stats, indent=2) + "\n")
        click.echo(f"statistics -> {json_out}")


def format_statistics(stats: dict) -> str:
    """The printed summary of :func:`object_statistics`' dict."""
    lines = [f"frames: {stats['frames']}  objects: {sum(stats['objects'].values())}", ""]
    lines.append(f"{'class':<15}{'objects':>8}{'/frame':>8}"
                 + "".join(f"{name:>9}" for name in LEVELS))
    for kind, n in stats["objects"].items():
        levels = stats["levels"].get(kind)
        cells = "".join(f"{levels[name]:>9}" for name in LEVELS) if levels else ""
        lines.append(f"{kind:<15}{n:>8}{stats['per_frame'][kind]:>8.2f}{cells}")
    lines += ["", "counted by the evaluator (nested): "
              + "  ".join(f"{kind} " + "/".join(str(stats["counted"][kind][d])
                                                for d in DIFFICULTIES)
                          for kind in ("Car", "Pedestrian", "Cyclist"))
              + "  (easy/moderate/hard)"]
    for kind, share in stats["shares"].items():
        lines.append(f"{kind}: moderate-not-easy {share['moderate_not_easy']:.1%}, occluded "
                     f"{share['occluded']:.1%}, truncated > 0.15 {share['truncated']:.1%}")
    lines += ["", "image sizes: " + ", ".join(f"{size} x{count}" for size, count
                                               in stats["image_sizes"].items())]
    return "\n".join(lines)
