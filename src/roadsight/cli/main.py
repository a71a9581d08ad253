"""``roadsight`` entry point: the command groups, and the mapping of user errors to exit 2."""

from __future__ import annotations

import os
import sys

import click

from roadsight.cli.lazy import LazyGroup
from roadsight.core.errors import RoadsightError

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


def _group(name: str, help_text: str, lazy: dict[str, tuple[str, str]]) -> LazyGroup:
    return LazyGroup(name=name, help=help_text, short_help=help_text.split("\n")[0], lazy=lazy,
                     context_settings=CONTEXT)


data = _group("data", "Data sets: make, split, validate and look at KITTI / Udacity data.", {
    "split": ("roadsight.cli.data_kitti:split", "Write a random train/val split of a KITTI root."),
    "check": ("roadsight.cli.data_kitti:check", "Validate a data set and print its statistics."),
    "synth": ("roadsight.cli.data_synth:synth", "Generate data from the synthetic world."),
    "preview": ("roadsight.cli.data_synth:preview", "Draw a contact sheet of frames and boxes."),
})
evaluate = _group("eval", "Score results with the official protocols.", {
    "kitti-object": ("roadsight.cli.eval_kitti_object:command",
                     "Official KITTI 2D object evaluation (AP|R40 and AP|R11)."),
    "kitti-tracking": ("roadsight.cli.eval_tracking:command",
                       "KITTI tracking evaluation through TrackEval (HOTA, CLEAR, IDF1)."),
})
bench = _group("bench", "Benchmarks against peers measured in the same run.", {
    "eval": ("roadsight.cli.bench_eval:command", "KITTI evaluator speed vs the C++ devkit."),
    "synth": ("roadsight.cli.bench_synth:command", "Synthetic world rendering speed."),
    "detect": ("roadsight.cli.bench_detect:command", "Detector speed vs peers (eager, ONNX)."),
    "drive": ("roadsight.cli.drive:bench", "Steering model latency and training throughput."),
    "track": ("roadsight.cli.track:bench", "Tracker speed, SORT vs ours, in the same run."),
    "train": ("roadsight.cli.bench_train:command",
              "Data-parallel training speed-up (torchrun, 1 vs 2 processes)."),
})

main_group = _group("roadsight", "roadsight: camera perception for autonomous driving.\n\n"
                    "Still-image detection (detect), video detection and tracking (video, "
                    "track) and end-to-end control (drive), with the official metrics (eval).", {
    "detect": ("roadsight.cli.detect:group", "Still-image detector: train, val, predict, export."),
    "video": ("roadsight.cli.video:group", "LSTM video detector on top of the detector."),
    "track": ("roadsight.cli.track:group", "Online multi-object tracking."),
    "drive": ("roadsight.cli.drive:group", "End-to-end steering: train, evaluate, drive, serve."),
    "demo": ("roadsight.cli.demo:command", "Run the whole pipeline on the synthetic world."),
})
for sub in (data, evaluate, bench):
    main_group.add_command(sub)


def main(argv: list[str] | None = None) -> None:
    """Run the CLI; a ``RoadsightError`` becomes one line on stderr and exit code 2."""
    from roadsight.core.distributed import is_main_process

    if not is_main_process():  # under torchrun rank 0 reports; the others' errors still show
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (for the life of the process)
    try:
        # With standalone_mode=False click returns the code of ``ctx.exit(code)``.
        code = main_group.main(args=argv, prog_name="roadsight", standalone_mode=False)
    except click.exceptions.Exit as stop:
        sys.exit(stop.exit_code)
    except click.ClickException as problem:
        problem.show()
        sys.exit(problem.exit_code)
    except click.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except RoadsightError as problem:
        click.echo(f"error: {problem}", err=True)
        sys.exit(2)
    sys.exit(code if isinstance(code, int) else 0)
