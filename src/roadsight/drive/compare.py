"""Table 5.1: train all seven rows with the same budget and seed, score them on the same block."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from roadsight.core.atomic import atomic_write_text
from roadsight.drive.config import DriveConfig
from roadsight.drive.evaluate import OpenLoopResult
from roadsight.drive.models import TABLE_ROWS
from roadsight.drive.train import train


@dataclass(frozen=True)
class TableRow:
    """One architecture's held-out scores next to the document's Table 5.1 numbers."""

    label: str
    result: OpenLoopResult
    doc_mae: float | None = None
    doc_std: float | None = None


def format_table(rows: Sequence[TableRow], title: str = "") -> str:
    """Plain-text table: ours (MAE, Std, RMSE, throttle MAE) | document (MAE, Std)."""
    if not rows:
        return "(no rows)"
    unit = rows[0].result.steering.unit
    zero = rows[0].result.zero
    head = f"{'architecture':<16} {'MAE':>7} {'Std':>7} {'RMSE':>7} {'thr MAE':>8} " \
           f"{'MAE/zero':>8} | {'doc MAE':>7} {'doc Std':>7}"
    lines = [title] if title else []
    lines += [f"steering in {unit}; {rows[0].result.frames} test frames; always-0 predictor: "
              f"MAE {zero.mae:.4f}, Std {zero.std:.4f}, RMSE {zero.rmse:.4f}", head,
              "-" * len(head)]
    for row in rows:
        s, t = row.result.steering, row.result.throttle
        doc = (f"{row.doc_mae:>7.3f} {row.doc_std:>7.3f}" if row.doc_mae is not None
               else f"{'':>7} {'':>7}")
        thr = f"{t.mae:>8.4f}" if t.n else f"{'n/a':>8}"
        lines.append(f"{row.label:<16} {s.mae:>7.4f} {s.std:>7.4f} {s.rmse:>7.4f} {thr} "
                     f"{s.mae / zero.mae if zero.mae else float('nan'):>8.3f} | {doc}")
    lines.append("doc = the document's Table 5.1 (Udacity simulator track 1, 'radians'); "
                 "different data: compare the ordering, not the values.")
    return "\n".join(lines)


def compare(base: DriveConfig, out_dir: str | Path, rows: Sequence[str] | None = None,
            progress: bool = True) -> list[TableRow]:
    """Train every row of Table 5.1 (or those labelled in ``rows``) and score each on the
    held-out block; writes ``out_dir/table.txt`` and ``out_dir/table.json``."""
    out_dir = Path(out_dir)
    table = []
    for label, arch, feedback, doc_mae, doc_std in TABLE_ROWS:
        if rows is not None and label not in rows:
            continue
        config = dataclasses.replace(base, model=dataclasses.replace(
            base.model, arch=arch, feedback=feedback))
        name = label.lower().replace(" ", "-")
        result = train(config, out_dir / name, progress=progress)
        if result.test is None:
            raise ValueError("compare needs a test block (config.test > 0)")
        table.append(TableRow(label, result.test, doc_mae, doc_std))
    text = format_table(table, f"Table 5.1 reproduction: {base.data}, {base.loop.steps} steps, "
                               f"seed {base.seed}, backbone {base.model.backbone.name}")
    atomic_write_text(out_dir / "table.txt", text + "\n")
    atomic_write_text(out_dir / "table.json", json.dumps(
        [{"architecture": r.label, **r.result.to_json_dict(), "doc_mae": r.doc_mae,
          "doc_std": r.doc_std} for r in table], indent=2) + "\n")
    return table
