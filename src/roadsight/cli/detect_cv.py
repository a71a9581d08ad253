"""``roadsight detect cv``: a preset cross-validated over labelled roots, next to its baseline."""

from __future__ import annotations

from pathlib import Path

import click

from roadsight.cli.paths import OutputPath

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


@click.command("cv", context_settings=CONTEXT)
@click.option("--config", "preset", default="kitti-fewshot-cpu", show_default=True,
              help="Preset name from configs/detect or a YAML path.")
@click.option("--data", required=True, multiple=True,
              type=click.Path(exists=True, file_okay=False),
              help="KITTI object root (two or more): each is held out once, the detector "
                   "trained on the others predicts all its frames.")
@click.option("--out", required=True, type=OutputPath(file_okay=False),
              help="Folder: OUT/fold-K/ runs, OUT/data/ the pooled out-of-fold result files, "
                   "OUT/cv.json, OUT/table.md (and the same under OUT/baseline/).")
@click.option("--zero-shot", is_flag=True,
              help="Score the preset's synthetic pretraining alone on every frame (no real "
                   "frame trained on), instead of training folds.")
@click.option("--baseline/--no-baseline", default=True, show_default=True,
              help="Also run the real-frames-alone-from-scratch baseline on the same folds "
                   "(data.synthetic=null, same steps) and print it next to the recipe.")
@click.option("--name", default=None, help="Row name in the table (default: the preset's).")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda, cuda:1 or auto.")
@click.argument("overrides", nargs=-1)
def cv(preset: str, data: tuple[str, ...], out: str, zero_shot: bool, baseline: bool,
       name: str | None, device: str, overrides: tuple[str, ...]) -> None:
    """Leave-one-root-out cross-validation, pooled into ONE KITTI evaluation; OVERRIDES are
    key=value config edits as for `detect train`."""
    from roadsight.core.atomic import atomic_write_text
    from roadsight.core.config import apply_overrides
    from roadsight.core.device import resolve_device
    from roadsight.detect.config import load_detect_config, preset_path
    from roadsight.detect.crossval import baseline_config, crossval, fold_plan, markdown_table

    fold_plan(data)  # refuse bad roots before any training
    config = apply_overrides(load_detect_config(preset), list(overrides))
    device = str(resolve_device(device))
    label = name or preset_path(preset).stem + (" zero-shot" if zero_shot else "")
    rows = [crossval(config, data, out, name=label, zero_shot=zero_shot, device=device)]
    if baseline:
        rows.append(crossval(baseline_config(config), data, Path(out) / "baseline",
                             name="real frames alone, from scratch", device=device))
    table = markdown_table([row.to_json_dict() for row in rows])
    atomic_write_text(Path(out) / "table.md", table + "\n")
    click.echo(rows[0].result.table())
    click.echo(table)
    click.echo(f"wrote {out}/cv.json, {out}/table.md")
