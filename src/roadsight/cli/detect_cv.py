"""``roadsight detect cv``: a preset cross-validated over labelled roots, next to its baseline;
``roadsight detect cv-table``: saved runs side by side, with their mean and spread;
``roadsight detect cv-ensemble``: saved runs merged into one ensemble and scored."""

from __future__ import annotations

from pathlib import Path

import click

from roadsight.cli.paths import OutputPath

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


class SeedList(click.ParamType):
    """``0,1,2,3``, ``0-3`` or a mix (``0-2,7``): distinct non-negative seeds, in order."""

    name = "SEEDS"

    def convert(self, value, param, ctx) -> list[int]:
        if isinstance(value, list):  # click may hand an already converted value back
            return value
        seeds: list[int] = []
        for part in str(value).split(","):
            first, _, last = part.strip().partition("-")
            try:
                span = range(int(first), int(last or first) + 1)
            except ValueError:
                self.fail(f"{part.strip()!r} is not a seed or a range like 0-3", param, ctx)
            if not span or int(first) < 0:
                self.fail(f"{part.strip()!r}: seeds are non-negative, ranges low-high", param,
                          ctx)
            seeds += span
        if len(set(seeds)) != len(seeds):
            self.fail(f"{value!r} names a seed twice", param, ctx)
        return seeds


@click.command("cv", context_settings=CONTEXT)
@click.option("--config", "preset", default="kitti-fewshot-cpu", show_default=True,
              help="Preset name from configs/detect or a YAML path.")
@click.option("--data", required=True, multiple=True,
              type=click.Path(exists=True, file_okay=False),
              help="KITTI object root (two or more): each is held out once, the detector "
                   "trained on the others predicts all its frames.")
@click.option("--out", required=True, type=OutputPath(file_okay=False),
              help="Folder: OUT/fold-K/ runs, OUT/data/ the pooled out-of-fold result files, "
                   "OUT/cv.json, OUT/table.md, OUT/plots/pr_CLASS.png (the pooled precision-"
                   "recall curves), and the same under OUT/baseline/.")
@click.option("--zero-shot", is_flag=True,
              help="Score the preset's synthetic pretraining alone on every frame (no real "
                   "frame trained on), instead of training folds.")
@click.option("--baseline/--no-baseline", default=True, show_default=True,
              help="Also run the real-frames-alone-from-scratch baseline on the same folds "
                   "(data.synthetic=null, same steps) and print it next to the recipe.")
@click.option("--seeds", type=SeedList(), default=None,
              help="Run the whole cross-validation once per seed (e.g. 0-3 or 0,2,5) into "
                   "OUT/seed-N/, and add each row's mean and standard deviation over the seeds "
                   "to the table. Default: once, with the config's seed, into OUT.")
@click.option("--name", default=None, help="Row name in the table (default: the preset's).")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda, cuda:1 or auto.")
@click.argument("overrides", nargs=-1)
def cv(preset: str, data: tuple[str, ...], out: str, zero_shot: bool, baseline: bool,
       seeds: list[int] | None, name: str | None, device: str,
       overrides: tuple[str, ...]) -> None:
    """Leave-one-root-out cross-validation, pooled into ONE KITTI evaluation; OVERRIDES are
    key=value config edits as for `detect train`."""
    from roadsight.core.config import apply_overrides
    from roadsight.core.device import resolve_device
    from roadsight.detect.config import load_detect_config, preset_path
    from roadsight.detect.crossval import cross_validate, fold_plan

    fold_plan(data)  # refuse bad roots before any training
    config = apply_overrides(load_detect_config(preset), list(overrides))
    label = name or preset_path(preset).stem + (" zero-shot" if zero_shot else "")
    results, table = cross_validate(config, data, out, name=label, seeds=seeds,
                                    zero_shot=zero_shot, baseline=baseline,
                                    device=str(resolve_device(device)))
    if seeds is None:
        click.echo(results[0].result.table())
    click.echo(table)
    saved = "cv.json" if seeds is None else "seed-N/cv.json"
    click.echo(f"wrote {out}/{saved}, {out}/table.md")


@click.command("cv-table", context_settings=CONTEXT)
@click.argument("runs", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--summary", default=None, metavar="NAME",
              help="Add the runs' mean and standard deviation (every cell, each fold's time) "
                   "as rows NAME: mean of N and NAME: sd of N. For one recipe over seeds.")
@click.option("--out", default=None, type=OutputPath(dir_okay=False),
              help="Also write the table to this Markdown file.")
def cv_table(runs: tuple[str, ...], summary: str | None, out: str | None) -> None:
    """The Markdown table of saved `detect cv` runs (RUNS: their OUT folders or cv.json
    files), one row each; they must have been scored on the same frames."""
    from roadsight.core.atomic import atomic_write_text
    from roadsight.detect.crossval import table_of_files

    table = table_of_files(runs, summary)
    if out:
        atomic_write_text(Path(out), table + "\n")
    click.echo(table)


@click.command("cv-ensemble", context_settings=CONTEXT)
@click.argument("runs", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--out", required=True, type=OutputPath(file_okay=False),
              help="Writes OUT/data/ (the ensemble's pooled out-of-fold result files), "
                   "OUT/cv.json and OUT/table.md (the runs' rows, then the ensemble's).")
@click.option("--name", default=None,
              help="The ensemble's row name (default: ensemble of N runs).")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda, cuda:1 or auto.")
def cv_ensemble(runs: tuple[str, ...], out: str, name: str | None, device: str) -> None:
    """Score the ensemble of saved `detect cv` runs (RUNS: their OUT folders or cv.json
    files, e.g. one preset over several seeds) as one run, training nothing: each held-out
    root is predicted by every run's model for that fold, their boxes merged by one NMS and
    box vote (what `detect val --model A --model B` does), all roots scored in ONE KITTI
    evaluation. The runs must hold out the same roots in the same order."""
    from roadsight.core.atomic import atomic_write_text
    from roadsight.core.device import resolve_device
    from roadsight.detect.crossval import markdown_table, read_cv_files
    from roadsight.detect.crossval_ensemble import ensemble_crossval

    label = name or f"ensemble of {len(runs)} runs"
    cv = ensemble_crossval(runs, out, name=label, device=str(resolve_device(device)))
    table = markdown_table([*read_cv_files(runs), cv.to_json_dict()])
    atomic_write_text(Path(out) / "table.md", table + "\n")
    click.echo(table)
    click.echo(f"wrote {out}/cv.json, {out}/table.md")
