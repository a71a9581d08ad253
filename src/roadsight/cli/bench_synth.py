"""``roadsight bench synth``: rendering speed of the synthetic world."""

from __future__ import annotations

import click


@click.command("synth")
@click.option("--frames", type=click.IntRange(min=1), default=20, show_default=True,
              help="Frames to time (after building the mesh prototypes and one warm-up frame).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the frames.")
def command(frames: int, seed: int) -> None:
    """Object frames per second at 1242x375 in one process (target: at least 10).

    Prints the speed of generating a frame (scene, render, labels) in wall-clock and CPU
    time, and of generating and writing it (PNG image + label file).
    """
    from roadsight.synth.benchmark import benchmark

    click.echo(benchmark(frames, seed).table())
