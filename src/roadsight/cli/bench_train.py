"""``roadsight bench train``: speed-up of data-parallel ``detect train`` (torchrun) here."""

from __future__ import annotations

from pathlib import Path

import click


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"{text!r} is not WIDTHxHEIGHT (e.g. 624x192)") from None
    return w, h


def _counts(text: str) -> list[int]:
    try:
        counts = [int(v) for v in text.split(",")]
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a list of process counts (e.g. 1,2)") from None
    if not counts or min(counts) < 1:
        raise click.BadParameter("process counts must be at least 1")
    return counts


@click.command("train")
@click.option("--config", "preset", default="squeezenet-v1", show_default=True,
              help="detect preset (configs/detect) or YAML path.")
@click.option("--input-size", default="624x192", show_default=True, help="WIDTHxHEIGHT.")
@click.option("--steps", type=click.IntRange(min=4), default=12, show_default=True,
              help="Optimizer steps per run (the first quarter is warm-up, not timed).")
@click.option("--batch-size", type=click.IntRange(min=1), default=4, show_default=True,
              help="Global batch: the same for every process count.")
@click.option("--processes", default="1,2", show_default=True,
              help="Process counts to compare, the first being the baseline.")
@click.option("--threads", type=click.IntRange(min=1), default=1, show_default=True,
              help="torch threads per process.")
@click.option("--frames", type=click.IntRange(min=1), default=16, show_default=True,
              help="Synthetic frames to train on (when no --data).")
@click.option("--data", type=click.Path(file_okay=False, exists=True), default=None,
              help="A KITTI object root instead of synthetic frames.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the synthetic frames, data order and initialisation.")
def command(preset: str, input_size: str, steps: int, batch_size: int, processes: str,
            threads: int, frames: int, data: str | None, seed: int) -> None:
    """Train the same recipe with 1 and 2 processes (torchrun, gloo on CPU) and print the
    training loop's seconds per step, images/s and the speed-up, with the run's CPU time
    and the load average (on a shared machine the CPU time distorts least)."""
    from roadsight.bench.train_scaling import benchmark, table

    rows, load = benchmark(preset=preset, input_size=_size(input_size), steps=steps,
                           batch_size=batch_size, processes=_counts(processes),
                           threads=threads, frames=frames, seed=seed,
                           data=Path(data) if data else None)
    click.echo(table(rows, load))
