"""Demo stages for end-to-end control: record, train the seven architectures, drive."""

from __future__ import annotations

from pathlib import Path
from typing import Any

# The synthetic world's side cameras sit 0.8 m off centre; the document's +-0.25 (for the
# Udacity simulator's cameras) over-corrects here (measured: Base CNN MAE 0.047 with 0.25 vs
# 0.033 with 0.06 on 1500 synthetic rows), so the demo uses the smaller offset.
SIDE_OFFSET = 0.06


def synth_steering(folder: Path, frames: int, seed: int, workers: int) -> dict[str, Any]:
    """Record a drive in the synthetic world as a Udacity simulator log."""
    from roadsight.report.contact_sheet import contact_sheet
    from roadsight.synth.steering_set import write_steering_set

    csv_path = write_steering_set(folder / "log", frames=frames, seed=seed, workers=workers)
    contact_sheet(folder / "log", folder / "preview.png", frames=8)
    return {"log": str(csv_path), "frames": frames}


def steering_table(folder: Path, log: Path, steps: int, seed: int) -> dict[str, Any]:
    """Train every row of Table 5.1 with one budget and score each on the held-out block."""
    from roadsight.core.config import apply_overrides
    from roadsight.drive.compare import compare, format_table
    from roadsight.drive.config import DriveConfig

    config = apply_overrides(DriveConfig(), [
        f"data={log}", f"seed={seed}", f"loop.steps={steps}", "threads=1",
        f"sequences.augment.side_offset={SIDE_OFFSET}"])
    # The seven rows only: PilotNet (drive compare's peer row) is ~10x slower per step on CPU
    # and the demo's time budget is fixed.
    table = compare(config, folder / "runs", progress=True, pilotnet=False)
    rows = [[r.label, r.result.steering.mae, r.result.steering.std, r.result.steering.rmse,
             r.doc_mae, r.doc_std] for r in table]
    zero = table[0].result.zero
    best = min(table, key=lambda r: r.result.steering.mae)
    name = best.label.lower().replace(" ", "-")
    return {"table": format_table(table), "rows": rows, "unit": table[0].result.steering.unit,
            "frames": table[0].result.frames, "zero": [zero.mae, zero.std, zero.rmse],
            "best": best.label, "best_checkpoint": str(folder / "runs" / name / "checkpoints"
                                                      / "last.pt")}


def lane_keeping(folder: Path, checkpoint: Path, label: str, seeds: list[int],
                 steps: int) -> dict[str, Any]:
    """Closed loop on unseen synthetic roads: the best model against the expert driver."""
    from roadsight import load
    from roadsight.drive.synth_loop import drive_lane, expert_driver, model_driver

    rows = []
    for name, driver in ((label, model_driver(load(checkpoint))), ("expert", expert_driver())):
        results = [drive_lane(seed, *driver, steps=steps, progress=True) for seed in seeds]
        km = sum(r.distance_m for r in results) / 1000
        rows.append([name, len(results), round(km, 3),
                     sum(r.departures for r in results) / max(km, 1e-9),
                     sum(r.mean_abs_offset_m for r in results) / len(results)])
    return {"rows": rows, "seeds": seeds, "steps": steps}
