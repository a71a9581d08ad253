"""``roadsight drive ...``: train, evaluate and compare the chapter-5 models, drive, serve.

Thin: parse options, call ``roadsight.drive``, print. torch is imported inside the commands.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from roadsight.cli.model_check import CheckedGroup, needs_task
from roadsight.cli.paths import OutputPath
from roadsight.core.errors import ConfigError, RoadsightError
from roadsight.core.resume import RESUME_HELP

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
# Counts and shares are checked by click, before anything is loaded or created.
COUNT = click.IntRange(min=1)
SPLIT_SHARE = click.FloatRange(0, 1, max_open=True)  # a held-out block: 0 = none
LAST_SHARE = click.FloatRange(0, 1, min_open=True)  # the evaluated block: never empty


@click.group(name="drive", context_settings=CONTEXT, cls=CheckedGroup,
             help="End-to-end steering (chapter 5): train, evaluate, compare, drive, serve.")
def group() -> None:
    pass


def _config(config_path: str | None, overrides: tuple[str, ...], **fields):
    """Defaults <- YAML preset <- named options <- ``--set key=value``."""
    import dataclasses

    from roadsight.core.config import apply_overrides, load_config
    from roadsight.drive.config import SIM_PRESET, DriveConfig
    from roadsight.drive.models import FEEDBACK_ARCHS, parse_arch

    config = load_config(DriveConfig, config_path or SIM_PRESET)
    model, backbone, loop = config.model, config.model.backbone, config.loop
    if fields.get("arch"):
        arch, feedback = parse_arch(fields["arch"])
        if fields.get("feedback"):
            if arch not in FEEDBACK_ARCHS:
                raise ConfigError(f"--feedback is only for l2fb and l2fbskip, not {arch} "
                                  "(l1 always feeds back its own output)")
            feedback = fields["feedback"]
        model = dataclasses.replace(model, arch=arch, feedback=feedback)
    elif fields.get("feedback"):
        model = dataclasses.replace(model, feedback=fields["feedback"])
    if fields.get("backbone"):
        backbone = dataclasses.replace(backbone, name=fields["backbone"])
    if fields.get("weights"):
        backbone = dataclasses.replace(backbone, weights=fields["weights"])
    if fields.get("steps") is not None:
        loop = dataclasses.replace(loop, steps=fields["steps"])
    config = dataclasses.replace(
        config, model=dataclasses.replace(model, backbone=backbone), loop=loop,
        **{k: fields[k] for k in ("data", "seed", "device", "test", "val", "threads",
                                  "smooth_steering") if fields.get(k) is not None},
        skip_missing=fields.get("skip_missing") or config.skip_missing)
    return apply_overrides(config, list(overrides))


def _notes(notes) -> None:
    """Each note once, on stderr (they are advice, not results)."""
    for note in notes:
        click.echo(f"note: {note}", err=True)


def _common_train_options(function, compare: bool = False):
    if compare:
        data_options = [
            click.option("--data", "data", multiple=True, type=click.Path(exists=True),
                         help="driving_log.csv, interpolated.csv, or a folder holding one; "
                         "repeat to train on several recordings (then test on --test LOG)."),
            click.option("--test", "test", multiple=True, help="A share of rows held out "
                         "at the end (e.g. 0.2), or LOG.csv to test on (repeatable: one "
                         "result row per recording)."),
        ]
    else:
        data_options = [
            click.option("--data", type=click.Path(exists=True), help="driving_log.csv, "
                         "interpolated.csv, or a folder holding one."),
            click.option("--test", type=SPLIT_SHARE,
                         help="Last fraction of rows held out for testing."),
        ]
    options = [
        *data_options,
        click.option("--config", "config_path", type=click.Path(exists=True, dir_okay=False),
                     help="YAML preset (default: configs/drive/sim.yaml, the simulator recipe); "
                     "options below override it."),
        click.option("--backbone", type=click.Choice(["sim", "vgg16", "pilotnet"]),
                     help="Feature extractor: the document's simulator CNN, frozen VGG16 fc1, "
                     "or NVIDIA PilotNet."),
        click.option("--weights", help="vgg16 only: 'imagenet' or a state-dict PATH."),
        click.option("--steps", type=COUNT, help="Optimizer steps (one N x M batch each)."),
        click.option("--seed", type=int, help="Seed for init, sampling and augmentation."),
        click.option("--val", type=SPLIT_SHARE, help="Fraction before the test block for "
                     "validation (best.pt by validation MAE)."),
        click.option("--smooth-steering", "smooth_steering", type=click.FloatRange(min=0),
                     metavar="SECONDS", help="Train on steering labels averaged over this "
                     "window (keyboard-driven logs are spikes of key presses); 0 = off."),
        click.option("--device", help="cpu, cuda, cuda:1 or auto."),
        click.option("--threads", type=COUNT, help="torch CPU threads (1 is fastest for the "
                     "simulator CNN on a shared machine)."),
        click.option("--skip-missing", is_flag=True, default=None,
                     help="Drop log rows whose images are missing (counted) instead of failing."),
        click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
                     help="Override any config field, e.g. --set optim.lr=3e-4 "
                     "--set sequences.augment.flip=0."),
    ]
    for option in reversed(options):
        function = option(function)
    return function


def _compare_options(function):
    return _common_train_options(function, compare=True)


@group.command(context_settings=CONTEXT)
@_common_train_options
@click.option("--arch", help="base, l1, l2, l2fb, l2fbskip, or a Table 5.1 row such as "
              "l2-fb-skip-gt / l2-fb-pre.")
@click.option("--feedback", type=click.Choice(["gt", "pre"]),
              help="Training feedback for l2fb / l2fbskip: ground truth or own prediction.")
@click.option("--out", type=OutputPath(file_okay=False), help="Run folder "
              "(default runs/drive/ARCH, with -gt or -pre for l2fb and l2fbskip, e.g. "
              "runs/drive/l2fbskip-gt).")
@click.option("--resume", is_flag=True, help=RESUME_HELP)
@click.option("--quiet", is_flag=True, help="No progress bar.")
def train(data, test, config_path, backbone, weights, steps, seed, val, smooth_steering, device,
          threads, skip_missing, overrides, arch, feedback, out, resume, quiet) -> None:
    """Train one chapter-5 model with truncated BPTT (N x M windows, loss eq. 5.1 or L1)."""
    from roadsight.drive.train import train as run_train

    if resume and out and (Path(out) / "config.yaml").is_file() and not config_path:
        config_path = str(Path(out) / "config.yaml")
    config = _config(config_path, overrides, data=data, backbone=backbone, weights=weights,
                     steps=steps, seed=seed, test=test, val=val, device=device,
                     threads=threads, skip_missing=skip_missing, arch=arch, feedback=feedback,
                     smooth_steering=smooth_steering)
    name = config.model.arch + (f"-{config.model.feedback}" if config.model.arch in
                                ("l2fb", "l2fbskip") else "")
    run_dir = Path(out) if out else Path("runs/drive") / name
    result = run_train(config, run_dir, resume=resume, progress=not quiet)
    _notes(result.notes)
    from roadsight.drive.memory import peak_rss_mb

    peak = peak_rss_mb()
    click.echo(f"run: {run_dir}  (last: {result.fit.last_path})"
               + (f"  peak memory {peak / 1024:.2f} GB" if peak else ""))
    if result.test is not None:
        t = result.test
        s, z, m = t.steering, t.zero, t.median
        click.echo(f"test ({t.frames} frames, steering in {s.unit}): MAE {s.mae:.4f} "
                   f"Std {s.std:.4f} RMSE {s.rmse:.4f} MAE/zero {t.ratio:.3f}  | always-0 MAE "
                   f"{z.mae:.4f}, training median ({t.median_value:+.3f}) MAE {m.mae:.4f}")


def _val_label(config: dict) -> tuple[str, float | None, float | None]:
    """A checkpoint's Table 5.1 row label and document numbers (PilotNet by its backbone)."""
    from roadsight.drive.compare import PILOTNET
    from roadsight.drive.models import TABLE_ROWS

    arch, fb = config["model"]["arch"], config["model"]["feedback"]
    if config["model"]["backbone"]["name"] == "pilotnet" and arch == "base":
        return PILOTNET, None, None
    return next(((r[0], r[3], r[4]) for r in TABLE_ROWS
                 if r[1] == arch and (r[2] == fb or arch == "l1" or r[2] is None)),
                (arch, None, None))


@group.command(context_settings=CONTEXT)
@click.option("--model", "models", multiple=True, required=True,
              callback=needs_task("drive"),
              type=click.Path(exists=True, dir_okay=False),
              help="Checkpoint(s) (.pt); repeat for one table row per model.")
@click.option("--data", "datas", multiple=True, required=True, type=click.Path(exists=True),
              help="Log to evaluate: driving_log.csv, interpolated.csv or its folder; repeat "
              "for one result row per recording.")
@click.option("--last", type=LAST_SHARE, default=1.0, show_default=True,
              help="Evaluate only the last fraction of rows (0.2 = the default test block).")
@click.option("--skip-missing", is_flag=True, help="Drop rows whose images are missing.")
@click.option("--json", "json_out", type=OutputPath(dir_okay=False),
              help="Write the scores as JSON (a list with one entry per model).")
@click.option("--plot", type=OutputPath(file_okay=False),
              help="Folder for predicted-vs-true steering plots (Fig. 5.12), one PNG per model.")
def val(models, datas, last, skip_missing, json_out, plot) -> None:
    """Open-loop MAE, Std and RMSE (eqs 5.2-5.4) on every frame, feeding back own outputs,
    next to always-0 and the training median on the same rows."""
    from roadsight import load
    from roadsight.core.atomic import atomic_write_text
    from roadsight.core.checkpoint import load_checkpoint
    from roadsight.datasets.steering import FrameStore
    from roadsight.drive.compare import TableRow, format_table, table_json
    from roadsight.drive.evaluate import evaluate_open_loop
    from roadsight.formats.udacity import read_steering_log

    logs = []
    for data in datas:
        log = read_steering_log(data, skip_missing=skip_missing)
        log = log[round(len(log) * (1 - last)):]
        for r, rows in enumerate(log.recordings()):
            suffix = f" #{r + 1}" if log.n_recordings > 1 else ""
            logs.append((f"{Path(log.path).parent.name}{suffix}", log[rows]))
    table = []
    for path in models:
        model = load(path)
        config = load_checkpoint(path, "drive")["config"]
        stats_file = Path(path).parent.parent / "train_stats.json"
        median = json.loads(stats_file.read_text())["train_median"] if stats_file.is_file() \
            else None
        store = FrameStore(tuple(config["sequences"]["frame_size"]), cache=False)
        results = tuple((name, evaluate_open_loop(model, log, store, progress=True,
                                                  train_median=median)) for name, log in logs)
        label, doc_mae, doc_std = _val_label(config)
        table.append(TableRow(label, results, doc_mae, doc_std))
        if plot:
            from roadsight.drive.plots import plot_steering_over_time

            plot_steering_over_time(Path(plot) / f"{Path(path).parent.parent.name}.png",
                                    results[0][1], title=f"{label} ({Path(path).name})")
    click.echo(format_table(table))
    if any(r.result.median is None for r in table):
        click.echo("training median: not known for a checkpoint without train_stats.json "
                   "next to its run's config", err=True)
    if json_out:
        # One recording: its scores also at the top level (the shape of a single result).
        payload = [{"model": str(p), **row, **(row["splits"][0] if len(row["splits"]) == 1
                                                else {})}
                   for p, row in zip(models, table_json(table), strict=True)]
        atomic_write_text(json_out, json.dumps(payload if len(payload) > 1 else payload[0],
                                               indent=2) + "\n")


group.add_command(val, "eval")


def _test_option(values: tuple[str, ...]) -> tuple[float | None, list[str]]:
    """``--test``: one share of rows, or log paths (never both)."""
    shares, paths = [], []
    for value in values:
        try:
            shares.append(float(value))
        except ValueError:
            if not Path(value).exists():
                raise ConfigError(f"--test {value}: neither a share of rows nor an existing "
                                  "log") from None
            paths.append(value)
    if (shares and paths) or len(shares) > 1:
        raise ConfigError("--test takes one share of rows (e.g. 0.2) or test logs, not both")
    if shares and not 0 < shares[0] < 1:
        raise ConfigError(f"--test {shares[0]}: a share of rows must be in (0, 1)")
    return (shares[0] if shares else None), paths


@group.command(context_settings=CONTEXT)
@_compare_options
@click.option("--folds", type=click.IntRange(min=2), help="Time-block cross-validation: K "
              "contiguous blocks of one recording, each held out once (mean +- std).")
@click.option("--gap", "gap_s", type=click.FloatRange(min=0), default=1.0, show_default=True,
              help="--folds: seconds of training rows removed on each side of the held-out "
              "block.")
@click.option("--protocol", type=click.Choice(["time-block", "folds", "recordings",
                                               "random-frames"]),
              help="time-block (default: the last --test share), folds (--folds K), "
              "recordings (--test LOG), random-frames (the leaky random split of --test share).")
@click.option("--no-pilotnet", is_flag=True, help="Leave out the PilotNet peer row.")
@click.option("--jobs", type=COUNT, default=1, show_default=True,
              help="Train this many (model, split) pairs at once, one process each.")
@click.option("--out", type=OutputPath(file_okay=False), default="runs/drive/compare",
              show_default=True, help="Folder for the runs and table.txt / table.json.")
@click.option("--rows", help="Comma-separated subset of rows, e.g. 'Base CNN,PilotNet'.")
@click.option("--quiet", is_flag=True, help="No progress bars.")
def compare(data, test, config_path, backbone, weights, steps, seed, val, smooth_steering, device,
            threads, skip_missing, overrides, folds, gap_s, protocol, no_pilotnet, jobs, out,
            rows, quiet) -> None:
    """Train and score all seven rows of Table 5.1 and PilotNet with the same budget, seed and
    splits, next to always-0 and the training median on the same rows."""
    from roadsight.drive.compare import compare as run_compare
    from roadsight.drive.compare import format_table
    from roadsight.drive.protocols import splits_for

    share, test_logs = _test_option(test)
    config = _config(config_path, overrides, data=data[0] if data else None, backbone=backbone,
                     weights=weights, steps=steps, seed=seed, test=share, val=val,
                     device=device, threads=threads, skip_missing=skip_missing,
                     smooth_steering=smooth_steering)
    splits = splits_for(config, list(data), test_logs, protocol, folds, gap_s)
    chosen = [r.strip() for r in rows.split(",")] if rows else None
    notes: list[str] = []
    table = run_compare(config, out, chosen, progress=not quiet, splits=splits,
                        pilotnet=not no_pilotnet, notes=notes, jobs=jobs)
    _notes(notes)
    click.echo(format_table(table))
    click.echo(f"written: {Path(out) / 'table.txt'}")


@group.command(context_settings=CONTEXT)
@click.option("--model", "model_path", required=True, type=click.Path(exists=True, dir_okay=False),
              callback=needs_task("drive"),
              help="Trained checkpoint (.pt) that steers the car.")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to bind; loopback unless you mean to expose it.")
@click.option("--port", type=click.IntRange(1, 65535), default=4567, show_default=True,
              help="The simulator connects to port 4567.")
@click.option("--speed", type=click.FloatRange(min=0), default=9.0, show_default=True,
              help="Set speed (mph) held by the PI controller (with --throttle pi).")
@click.option("--throttle", type=click.Choice(["pi", "model"]), default="pi", show_default=True,
              help="Throttle from the PI speed loop or from the model's throttle output.")
@click.option("--record", type=OutputPath(file_okay=False),
              help="Record every answered frame as a Udacity log in this folder (IMG/ and "
                   "driving_log.csv, appended row by row, so nothing is lost however the "
                   "server stops; an existing log is continued).")
@click.option("--max-messages", type=COUNT,
              help="Stop after this many telemetry messages (answered or rejected).")
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=0, min_open=True),
              help="Stop after this many seconds.")
def serve(model_path, host, port, speed, throttle, record, max_messages, timeout_s) -> None:
    """Serve the Udacity simulator's autonomous mode (socket.io, Engine.IO 3) until Ctrl-C,
    SIGTERM, --max-messages or --timeout."""
    import logging

    from roadsight import load
    from roadsight.drive.serve import serve as run_serve

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    for chatty in ("socketio", "engineio", "socketio.server", "engineio.server"):
        logging.getLogger(chatty).setLevel(logging.WARNING)  # they log every frame in full
    model = load(model_path)
    click.echo(f"serving {model_path} on {host}:{port} (Ctrl-C or SIGTERM to stop)", err=True)
    driver = run_serve(model, host=host, port=port, set_speed=speed, throttle=throttle,
                       record_dir=record, max_messages=max_messages, timeout_s=timeout_s)
    click.echo(f"answered {driver.answered} telemetry messages, rejected {driver.rejected}")
    if driver.recording_error:
        click.echo(f"recording stopped early: {driver.recording_error}", err=True)


@group.group(context_settings=CONTEXT)
def carracing() -> None:
    """Closed loop in gymnasium CarRacing-v3: collect demonstrations, train, evaluate."""


@carracing.command(context_settings=CONTEXT)
@click.option("--out", required=True, type=OutputPath(file_okay=False),
              help="Folder for driving_log.csv and IMG/ (the Udacity log format).")
@click.option("--seeds", default="0-9", show_default=True, help="Training tracks, e.g. 0-9.")
@click.option("--steps", type=COUNT, default=1000, show_default=True, help="Steps per track.")
@click.option("--recovery", type=click.FloatRange(0, 1), default=0.02, show_default=True,
              help="Per-step chance of a steering perturbation (recovery data).")
@click.option("--seed", type=int, default=0, show_default=True, help="Perturbation seed.")
def collect(out, seeds, steps, recovery, seed) -> None:
    """Record a pure-pursuit expert's demonstrations (with recovery data)."""
    from roadsight.drive.carracing import collect as run_collect
    from roadsight.drive.carracing import parse_seeds, summarize

    stats = run_collect(out, parse_seeds(seeds), steps=steps, recovery=recovery, seed=seed)
    click.echo(json.dumps({"expert_with_perturbations": summarize(stats)}, indent=2))


@carracing.command(name="train", context_settings=CONTEXT)
@click.option("--data", required=True, type=click.Path(exists=True),
              help="Folder written by 'carracing collect'.")
@click.option("--arch", default="l2-fb-skip-gt", show_default=True,
              help="Any architecture of 'drive train'.")
@click.option("--steps", type=COUNT, help="Optimizer steps.")
@click.option("--seed", type=int, help="Seed.")
@click.option("--threads", type=COUNT, help="torch CPU threads.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override any config field.")
@click.option("--out", type=OutputPath(file_okay=False), help="Run folder "
              "(default runs/drive/carracing/ARCH).")
@click.option("--resume", is_flag=True, help=RESUME_HELP)
@click.option("--quiet", is_flag=True, help="No progress bar.")
def carracing_train(data, arch, steps, seed, threads, overrides, out, resume, quiet) -> None:
    """Train on CarRacing frames (96x96, the status bar blanked but for the speedometer;
    configs/drive/carracing.yaml)."""
    import dataclasses

    from roadsight.core.config import apply_overrides
    from roadsight.core.resume import resume_base
    from roadsight.drive.carracing import default_config
    from roadsight.drive.config import DriveConfig
    from roadsight.drive.models import parse_arch
    from roadsight.drive.train import train as run_train

    run_dir = Path(out) if out else Path("runs/drive/carracing") / arch
    config = resume_base(run_dir, DriveConfig, default_config()) if resume else default_config()
    arch_name, feedback = parse_arch(arch)
    config = dataclasses.replace(
        config, data=data, model=dataclasses.replace(config.model, arch=arch_name,
                                                     feedback=feedback),
        seed=config.seed if seed is None else seed, threads=threads,
        loop=config.loop if steps is None else dataclasses.replace(config.loop, steps=steps))
    config = apply_overrides(config, list(overrides))
    result = run_train(config, run_dir, resume=resume, progress=not quiet)
    click.echo(f"run: {run_dir}")
    if result.test is not None:
        s = result.test.steering
        click.echo(f"open-loop test: steering MAE {s.mae:.4f} Std {s.std:.4f} RMSE {s.rmse:.4f}")


@carracing.command(context_settings=CONTEXT)
@click.option("--data", required=True, type=click.Path(exists=True),
              help="Demonstrations the model was trained on (folder written by 'collect').")
@click.option("--model", "model_path", required=True,
              callback=needs_task("drive"),
              type=click.Path(exists=True, dir_okay=False),
              help="Checkpoint that drives the first iteration (trained on --data).")
@click.option("--seeds", default="10-39", show_default=True,
              help="Training tracks, split evenly over the iterations (new tracks each one); "
                   "keep them apart from the held-out evaluation tracks.")
@click.option("--iterations", type=COUNT, default=3, show_default=True,
              help="Drive / label / aggregate / retrain rounds.")
@click.option("--steps", type=COUNT, help="Optimizer steps per retraining (default: the "
                                          "checkpoint's).")
@click.option("--collect-steps", type=COUNT, default=1000, show_default=True,
              help="Steps per track while the model drives.")
@click.option("--beta", type=click.FloatRange(0, 1), default=0.0, show_default=True,
              help="Per-step chance that the expert's action runs instead of the model's.")
@click.option("--seed", type=int, default=0, show_default=True, help="Mixing seed.")
@click.option("--threads", type=COUNT, default=1, show_default=True, help="torch CPU threads.")
@click.option("--out", required=True, type=OutputPath(file_okay=False),
              help="Folder for iterK/{demos,data,run} and dagger.json.")
@click.option("--quiet", is_flag=True, help="No progress bars.")
def dagger(data, model_path, seeds, iterations, steps, collect_steps, beta, seed, threads, out,
           quiet) -> None:
    """DAgger: the model drives, the expert labels the frames it sees, retrain on the union."""
    from roadsight.drive.carracing import parse_seeds
    from roadsight.drive.dagger import dagger as run_dagger

    history = run_dagger(data, model_path, parse_seeds(seeds), iterations, out, steps=steps,
                         collect_steps=collect_steps, beta=beta, seed=seed, threads=threads,
                         progress=not quiet)
    for h in history:
        click.echo(f"iteration {h.iteration}: driven by {h.driven_by}: return "
                   f"{h.driving['return_mean']:.1f} +- {h.driving['return_std']:.1f}, "
                   f"interventions {h.driving['interventions']:.2f}/episode on seeds "
                   f"{h.seeds[0]}-{h.seeds[-1]}; {h.frames} frames -> {h.checkpoint}")
    click.echo(f"final model: {history[-1].checkpoint}")


@carracing.command(name="eval", context_settings=CONTEXT)
@click.option("--model", "model_path", type=click.Path(exists=True, dir_okay=False),
              callback=needs_task("drive"),
              help="Checkpoint to drive with (pixels only).")
@click.option("--expert", is_flag=True, help="Drive the privileged expert instead.")
@click.option("--seeds", default="1000-1019", show_default=True, help="Held-out tracks.")
@click.option("--limit", type=COUNT, default=1000, show_default=True,
              help="The registered time limit at which return and completion are reported.")
@click.option("--max-steps", type=COUNT, default=2000, show_default=True,
              help="Drive on to this many steps for the second completion figure.")
@click.option("--video", type=OutputPath(dir_okay=False),
              help="Animated GIF (NAME.gif) of the first episode.")
@click.option("--json", "json_out", type=OutputPath(dir_okay=False), help="Write scores.")
def carracing_eval(model_path, expert, seeds, limit, max_steps, video, json_out) -> None:
    """Closed-loop scores on held-out tracks: return, completion, laps, autonomy, smoothness."""
    from tqdm import tqdm

    from roadsight.core.atomic import atomic_write_text
    from roadsight.drive.carracing import (
        PurePursuitExpert,
        drive_episode,
        make_env,
        model_policy,
        parse_seeds,
        save_gif,
        summarize,
    )

    if expert == bool(model_path):
        raise RoadsightError("give exactly one of --model PATH or --expert")
    if max_steps < limit:
        raise RoadsightError(f"--max-steps {max_steps} is below --limit {limit}: the episode "
                             "must reach the time limit to be scored at it")
    if video and Path(video).suffix.lower() != ".gif":
        raise RoadsightError(f"--video {video}: name a .gif file (the episode is written as an "
                             "animated GIF)")
    if expert:
        teacher = PurePursuitExpert()
        policy, reset = (lambda obs, env: teacher.action(env)), (lambda: None)
    else:
        from roadsight import load

        model = load(model_path)
        policy, reset = model_policy(model), model.reset
    env = make_env(max_steps=max_steps + 60)
    stats = []
    for i, seed in enumerate(tqdm(parse_seeds(seeds), desc="episodes", leave=False)):
        reset()
        stats.append(drive_episode(env, seed, policy, limit=limit, max_steps=max_steps,
                                   keep_frames=bool(video) and i == 0))
    env.close()
    if video:
        save_gif(video, stats[0].frames)
    summary = summarize(stats)
    per_episode = [{k: v for k, v in vars(s).items() if k != "frames"} | {
        "autonomy": s.autonomy} for s in stats]
    click.echo(json.dumps(summary, indent=2))
    if json_out:
        atomic_write_text(json_out, json.dumps({"summary": summary, "episodes": per_episode},
                                               indent=2) + "\n")


@group.command(name="closed-loop", context_settings=CONTEXT)
@click.option("--model", "model_path", type=click.Path(exists=True, dir_okay=False),
              callback=needs_task("drive"),
              help="Checkpoint trained on synthetic-world recordings.")
@click.option("--expert", is_flag=True, help="Drive the world's pure-pursuit teacher instead.")
@click.option("--seeds", default="900-901", show_default=True,
              help="Unseen roads (synthetic-world seeds not used for recording).")
@click.option("--steps", type=COUNT, default=300, show_default=True,
              help="Steps per road (0.1 s each).")
@click.option("--speed", type=click.FloatRange(min=0, min_open=True), default=15.0,
              show_default=True, help="Set speed (mph).")
@click.option("--json", "json_out", type=OutputPath(dir_okay=False), help="Write scores.")
def closed_loop(model_path, expert, seeds, steps, speed, json_out) -> None:
    """Lane keeping in the synthetic world: departures per km and mean |lateral offset|."""
    from roadsight.core.atomic import atomic_write_text
    from roadsight.drive.carracing import parse_seeds
    from roadsight.drive.synth_loop import drive_lane, expert_driver, model_driver

    if expert == bool(model_path):
        raise RoadsightError("give exactly one of --model PATH or --expert")
    if expert:
        driver = expert_driver()
    else:
        from roadsight import load

        driver = model_driver(load(model_path))
    results = [drive_lane(seed, *driver, steps=steps, speed_mph=speed, progress=True)
               for seed in parse_seeds(seeds)]
    km = sum(r.distance_m for r in results) / 1000
    summary = {"roads": len(results), "km": km,
               "departures_per_km": sum(r.departures for r in results) / max(km, 1e-9),
               "mean_abs_offset_m": sum(r.mean_abs_offset_m for r in results) / len(results),
               "roads_detail": [r.to_json_dict() for r in results]}
    click.echo(json.dumps(summary, indent=2))
    if json_out:
        atomic_write_text(json_out, json.dumps(summary, indent=2) + "\n")


@group.command(context_settings=CONTEXT)
@click.option("--backbone", "backbones", multiple=True, default=("sim", "pilotnet"),
              show_default=True, type=click.Choice(["sim", "pilotnet", "vgg16"]),
              help="Backbones to time (repeat the option).")
@click.option("--repeats", type=COUNT, default=200, show_default=True, help="step() calls timed.")
@click.option("--threads", type=COUNT, default=1, show_default=True, help="torch CPU threads.")
def bench(backbones, repeats, threads) -> None:
    """Per-frame step() latency of every architecture and backbone, and training frames/s."""
    from roadsight.drive.bench import bench_drive, format_speed

    click.echo(format_speed(bench_drive(tuple(backbones), repeats, threads=threads), threads))


@group.command(context_settings=CONTEXT)
@click.option("--model", "model_path", required=True,
              callback=needs_task("drive"),
              type=click.Path(exists=True, dir_okay=False), help="Checkpoint (.pt).")
@click.option("--data", required=True, type=click.Path(exists=True),
              help="Log whose centre frames to drive through.")
@click.option("--out", required=True, type=OutputPath(dir_okay=False),
              help="Video to write: NAME.mp4 (mp4v) or NAME.gif (animated GIF).")
@click.option("--last", type=LAST_SHARE, default=0.2, show_default=True,
              help="Use the last fraction of rows (the default test block).")
@click.option("--max-frames", type=COUNT, default=300, show_default=True,
              help="At most this many frames (from the start of that block).")
def predict(model_path, data, out, last, max_frames) -> None:
    """Comparison video: frames with true and predicted steering and a running plot."""
    from roadsight import load
    from roadsight.core.checkpoint import load_checkpoint
    from roadsight.datasets.steering import FrameStore
    from roadsight.drive.evaluate import evaluate_open_loop
    from roadsight.drive.overlay import write_comparison
    from roadsight.formats.udacity import read_camera_image, read_steering_log

    if Path(out).suffix.lower() not in (".mp4", ".gif"):
        raise RoadsightError(f"--out {out}: name a .mp4 or .gif file")
    log = read_steering_log(data)
    log = log[round(len(log) * (1 - last)):][:max_frames]
    model = load(model_path)
    size = tuple(load_checkpoint(model_path, "drive")["config"]["sequences"]["frame_size"])
    result = evaluate_open_loop(model, log, FrameStore(size, cache=False))
    frames = [read_camera_image(p) for p in log.center]
    write_comparison(out, frames, result.truth[:, 0], result.predicted[:, 0])
    click.echo(f"wrote {out} ({len(frames)} frames; steering MAE {result.steering.mae:.4f})")
