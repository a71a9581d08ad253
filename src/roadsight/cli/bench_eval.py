"""``roadsight bench eval``: KITTI 2D evaluator speed on a KITTI-val-sized synthetic set."""

from __future__ import annotations

import click


@click.command(name="eval")
@click.option("--frames", "n_frames", type=click.IntRange(1), default=3769, show_default=True,
              help="Frames in the synthetic set (3769 = KITTI's usual val split).")
@click.option("--repeats", type=click.IntRange(1), default=3, show_default=True,
              help="Timed runs of the API and of the CLI each; the best is reported.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the synthetic labels and detections.")
def command(n_frames: int, repeats: int, seed: int) -> None:
    """Time `evaluate_kitti_object` and the whole `roadsight eval kitti-object` command.

    Writes a synthetic set (labels with DontCare, truncation and occlusion; detections with
    jitter, duplicates, confusions and false positives) to a temporary folder, then compares
    the times with the C++ devkit's reference time of 0.4 s on this machine (a figure, not a
    measurement: the devkit is not installed). Targets: API <= 0.4 s, CLI <= 0.8 s.
    """
    from roadsight.bench.eval_speed import measure_eval_speed

    click.echo(f"writing {n_frames} synthetic frames and timing ...", err=True)
    click.echo(measure_eval_speed(n_frames=n_frames, repeats=repeats, seed=seed).report())
