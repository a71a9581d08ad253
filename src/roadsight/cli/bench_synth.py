"""``roadsight bench synth``: rendering speed of the synthetic world."""

from __future__ import annotations

import click


@click.command("synth")
@click.option("--frames", type=click.IntRange(min=1), default=20, show_default=True,
              help="Frames to time (after building the mesh prototypes and one warm-up frame).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the frames.")
def command(frames: int, seed: int) -> None:
    """Object frames per second at 1242x375 in one process (target: at least 10).

    Prints the speed of generating a frame (scene, render, labels) and of generating and
    writing it (PNG image + label file) on one thread, each in wall-clock frames per second
    and in frames per CPU-second, and the wall-clock speed with the writer thread that
    `data synth object` uses. The bar (generate + write on one core) applies to wall clock
    on a quiet machine; on a loaded one quote the frames per CPU-second, which other
    processes distort least.
    """
    from roadsight.synth.benchmark import benchmark

    click.echo(benchmark(frames, seed).table())
