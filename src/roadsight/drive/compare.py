"""Table 5.1: train all seven rows (and PilotNet) with the same budget and seed on the same
splits, and score them next to the trivial baselines on exactly the same rows.

A protocol (``drive.protocols``) gives one or more train/test splits; every model is trained
once per split. The table shows, per model, the MAE as mean +- std over the splits, the ratio
to always-0 (mean MAE over mean always-0 MAE: below 1 beats steering straight), the MAE against
labels smoothed over 0.5 s, and one row per split underneath. The baselines (always 0, the
training median) are scored on the very rows each model was scored on.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import RoadsightError
from roadsight.datasets.steering import FrameStore
from roadsight.drive.config import DriveConfig
from roadsight.drive.evaluate import SMOOTH_S, OpenLoopResult
from roadsight.drive.models import TABLE_ROWS
from roadsight.drive.protocols import Split
from roadsight.drive.train import load_data, resolve_config, train_on
from roadsight.metrics.spread import mean_std
from roadsight.metrics.steering import ErrorStats

PILOTNET = "PilotNet"  # NVIDIA PilotNet (Base head on the pilotnet backbone): the peer


@dataclass(frozen=True)
class TableRow:
    """One model's held-out scores on every split, next to the document's Table 5.1 numbers."""

    label: str
    results: tuple[tuple[str, OpenLoopResult], ...]
    doc_mae: float | None = None
    doc_std: float | None = None

    @property
    def result(self) -> OpenLoopResult:
        """The first split's result (the only one under the time-block protocol)."""
        return self.results[0][1]


def _stats(result: OpenLoopResult, which: str) -> tuple[ErrorStats, ErrorStats | None]:
    """(stats vs labels, stats vs smoothed labels) of the model or one of its baselines."""
    if which == "model":
        return result.steering, result.smoothed
    if which == "zero":
        return result.zero, result.zero_smoothed
    return result.median, None


def _line(label: str, results: Sequence[OpenLoopResult], which: str) -> str:
    raw = [_stats(r, which)[0] for r in results]
    smooth = [_stats(r, which)[1] for r in results]
    mae, mae_sd = mean_std([s.mae for s in raw], ddof=0)
    zero = float(np.mean([r.zero.mae for r in results]))
    ratio = mae / zero if zero else float("nan")
    sm = f"{np.mean([s.mae for s in smooth]):>8.4f}" if all(smooth) else f"{'-':>8}"
    std = np.mean([s.std for s in raw])
    bias = np.mean([s.mean_error for s in raw])
    return (f"{label:<16} {mae:>7.4f} {mae_sd:>7.4f} {ratio:>8.3f} {sm} {std:>7.4f} "
            f"{bias:>+8.4f}")


def format_table(rows: Sequence[TableRow], title: str = "") -> str:
    """Plain-text table: every model and the baselines on the same rows, then per split."""
    if not rows:
        return "(no rows)"
    first = rows[0].results
    unit = first[0][1].steering.unit
    frames = sum(r.frames for _, r in first)
    head = (f"{'model':<16} {'MAE':>7} {'+-':>7} {'MAE/zero':>8} {'MAE sm':>8} {'Std':>7} "
            f"{'bias':>8} | {'doc MAE':>7}")
    lines = [title] if title else []
    lines += [f"steering in {unit}; {len(first)} split(s), {frames} scored frames; MAE = mean "
              f"(+- std) over splits; MAE/zero = mean MAE / mean always-0 MAE on the same rows; "
              f"MAE sm = against labels smoothed over {SMOOTH_S:g} s; bias = mean error",
              head, "-" * len(head)]
    for row in rows:
        doc = f"{row.doc_mae:>7.3f}" if row.doc_mae is not None else f"{'':>7}"
        lines.append(_line(row.label, [r for _, r in row.results], "model") + f" | {doc}")
    base_results = [r for _, r in first]
    lines.append(_line("always 0", base_results, "zero") + " |")
    if all(r.median is not None for r in base_results):
        value = np.mean([r.median_value for r in base_results])
        lines.append(_line(f"train med {value:+.3f}", base_results, "median") + " |")
    if len(first) > 1:
        lines.append("")
        lines.append("per split: MAE (MAE/zero)")
        names = [name for name, _ in first]
        lines.append(f"{'model':<16} " + " ".join(f"{n[:15]:>15}" for n in names))
        for row in rows:
            lines.append(f"{row.label:<16} " + " ".join(
                f"{r.steering.mae:>7.4f} ({r.ratio:.2f})" for _, r in row.results))
        lines.append(f"{'always 0':<16} " + " ".join(
            f"{r.zero.mae:>7.4f} ({1:.2f})" for r in base_results))
        lines.append(f"{'frames':<16} " + " ".join(f"{r.frames:>15d}" for r in base_results))
    if any(r.doc_mae is not None for r in rows):
        lines.append("doc = the document's Table 5.1 (Udacity simulator track 1, 'radians'); "
                     "different data: compare the ordering, not the values.")
    return "\n".join(lines)


def table_json(rows: Sequence[TableRow]) -> list[dict]:
    """Every model's per-split scores (baselines included in each split's entry)."""
    out = []
    for row in rows:
        maes = [r.steering.mae for _, r in row.results]
        zeros = [r.zero.mae for _, r in row.results]
        out.append({"architecture": row.label, "doc_mae": row.doc_mae, "doc_std": row.doc_std,
                    "mae_mean": float(np.mean(maes)), "mae_std": mean_std(maes, ddof=0)[1],
                    "zero_mae_mean": float(np.mean(zeros)),
                    "ratio_to_zero": float(np.mean(maes) / np.mean(zeros)),
                    "splits": [{"split": name, **r.to_json_dict()}
                               for name, r in row.results]})
    return out


def model_rows(rows: Sequence[str] | None, pilotnet: bool
               ) -> list[tuple[str, str, str | None, str | None, float | None, float | None]]:
    """(label, arch, feedback, backbone or None, doc MAE, doc Std) of the chosen rows."""
    chosen = [(label, arch, fb, None, mae, std) for label, arch, fb, mae, std in TABLE_ROWS]
    if pilotnet:
        chosen.append((PILOTNET, "base", None, "pilotnet", None, None))
    if rows is None:
        return chosen
    known = {c[0] for c in chosen}
    unknown = [r for r in rows if r not in known]
    if unknown:
        raise RoadsightError(f"--rows: unknown {', '.join(unknown)}; choose from "
                             f"{', '.join(sorted(known))}")
    return [c for c in chosen if c[0] in rows]


def time_block_splits(config: DriveConfig) -> list[Split]:
    """The default protocol: train on the first rows, test on the last ``config.test``."""
    train_log, val_log, test_log = load_data(config)
    if not len(test_log):
        raise RoadsightError("compare needs a held-out block: --test must be > 0")
    return [Split(f"last {config.test:.0%}", train_log, test_log, val=val_log)]


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in text.lower()).strip("-")


def _run_one(job: tuple) -> tuple[OpenLoopResult, tuple[str, ...]]:
    """Train and score one (model, split) pair (in a worker process when ``jobs`` > 1)."""
    config, run_dir, split, store, progress = job
    result = train_on(config, run_dir, split.train, split.val or split.test[:0], split.test,
                      split.test_rows, store, progress=progress)
    return result.test, result.notes


def _fill(store: FrameStore, splits: Sequence[Split]) -> None:
    """Decode every frame the splits use once, before worker processes fork (they share it)."""
    for split in splits:
        for log in (split.train, split.test):
            for camera in (log.center, log.left or (), log.right or ()):
                for path in camera:
                    store(path)


def compare(base: DriveConfig, out_dir: str | Path, rows: Sequence[str] | None = None,
            progress: bool = True, splits: Sequence[Split] | None = None,
            pilotnet: bool = True, notes: list[str] | None = None, jobs: int = 1
            ) -> list[TableRow]:
    """Train every chosen row on every split and score it there; writes
    ``out_dir/table.txt`` and ``out_dir/table.json``. Without ``splits``, the time-block
    protocol (``base.test``). What the user should hear once is appended to ``notes``.
    ``jobs`` > 1 trains that many (model, split) pairs at once in forked processes (one
    torch thread each; the results are the same as with one job)."""
    out_dir = Path(out_dir)
    base = resolve_config(base)
    splits = list(splits) if splits is not None else time_block_splits(base)
    store = FrameStore(base.sequences.frame_size, base.sequences.cache)  # decoded once
    notes = notes if notes is not None else []
    chosen = model_rows(rows, pilotnet)
    work = []
    for label, arch, feedback, backbone, _, _ in chosen:
        model = dataclasses.replace(base.model, arch=arch, feedback=feedback)
        if backbone is not None:
            model = dataclasses.replace(model, backbone=dataclasses.replace(
                model.backbone, name=backbone, motion=0, correlation=0))
        config = dataclasses.replace(base, model=model)
        for split in splits:
            run_dir = out_dir / _slug(label) / (_slug(split.name) if len(splits) > 1 else "")
            work.append((config, run_dir, split, store, progress and jobs == 1))
    if jobs > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        if base.sequences.cache:
            _fill(store, splits)
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("fork")) as pool:
            done = list(pool.map(_run_one, work))
    else:
        done = [_run_one(job) for job in work]
    table: list[TableRow] = []
    for i, (label, _, _, _, doc_mae, doc_std) in enumerate(chosen):
        mine = done[i * len(splits):(i + 1) * len(splits)]
        for _, said in mine:
            notes += [n for n in said if n not in notes]
        table.append(TableRow(label, tuple((split.name, result) for split, (result, _)
                                           in zip(splits, mine, strict=True)),
                              doc_mae, doc_std))
    text = format_table(table, f"Table 5.1 reproduction: {base.data}, {base.loop.steps} steps, "
                               f"seed {base.seed}, backbone {base.model.backbone.name}, "
                               f"loss {base.loss}")
    atomic_write_text(out_dir / "table.txt", text + "\n" + "".join(f"note: {n}\n"
                                                                    for n in notes))
    atomic_write_text(out_dir / "table.json", json.dumps(table_json(table), indent=2) + "\n")
    return table
