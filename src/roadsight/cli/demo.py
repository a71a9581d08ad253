"""``roadsight demo``: the main job."""

from __future__ import annotations

from pathlib import Path

import click

from roadsight.cli.paths import OutputPath


@click.command("demo")
@click.option("--budget", type=click.Choice(["small", "full"]), default="small",
              show_default=True,
              help="small: about 25 minutes on 2 idle CPU cores; full: the document's "
                   "recipes (overnight or on a GPU).")
@click.option("--out", type=OutputPath(file_okay=False, path_type=Path), default=Path("runs/demo"),
              show_default=True, help="Folder for every stage's output and report.html.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the synthetic world, of training and of every random choice "
                   "(the held-out test roads and tracks are fixed).")
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True,
              help="Processes used to render synthetic data.")
@click.option("--force", is_flag=True,
              help="Redo every stage (by default a stage finished before with the same "
                   "seed, budget and upstream stages is skipped).")
def command(budget: str, out: Path, seed: int, workers: int, force: bool) -> None:
    """Run the whole pipeline on the synthetic world and write OUT/report.html.

    Stages: synthesise KITTI object data and evaluate a simulated detector with the official
    KITTI protocol; train, evaluate and export the detector; synthesise tracking sequences,
    train the F&D temporal detector and compare SORT with our tracker on its detections and
    the detector's (TrackEval); train the seven steering architectures, drive unseen roads in
    closed loop, and drive CarRacing. Each stage caches its output under its inputs (seed,
    budget, the stages it reads), so an interrupted demo resumes and a new seed or budget
    redoes what it changes.
    """
    from roadsight.demo.pipeline import run_demo

    outcomes, report = run_demo(out, budget, seed, workers, force)
    for outcome in outcomes:
        table = outcome.summary.get("table")
        if table:
            click.echo(f"\n{outcome.title}\n{table}")
    click.echo(f"\nreport: {report}")
