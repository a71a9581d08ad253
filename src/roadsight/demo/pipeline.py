"""``roadsight demo``: every stage of the pipeline on the synthetic world, then one report."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from roadsight.core.errors import RoadsightError
from roadsight.demo import stages_detection
from roadsight.demo.report import write_report
from roadsight.demo.runner import Stage, StageOutcome, run_stages


@dataclass(frozen=True)
class Budget:
    """How much work each stage does; ``small`` fits 30 minutes on 2 CPU cores."""

    name: str
    object_frames: int


BUDGETS = {
    "small": Budget("small", object_frames=150),
    "full": Budget("full", object_frames=7481),
}


def build_stages(budget: Budget, out_dir: Path, seed: int, workers: int) -> list[Stage]:
    """The stage list; later stages read earlier stages' folders under ``out_dir``."""
    kitti = out_dir / "synth-object" / "kitti"
    return [
        Stage("synth-object", "synthesise KITTI object frames",
              lambda f: stages_detection.synth_object(f, budget.object_frames, seed, workers),
              estimate_s=budget.object_frames / 8),
        Stage("simulated-detector", "evaluate a simulated detector with the KITTI protocol",
              lambda f: stages_detection.simulated_detector_eval(f, kitti, seed),
              estimate_s=5),
    ]


def run_demo(out_dir: str | Path = "runs/demo", budget: str = "small", seed: int = 0,
             workers: int = 2, force: bool = False) -> tuple[list[StageOutcome], Path]:
    """Run (or resume) the demo; returns the stage outcomes and the report path."""
    if budget not in BUDGETS:
        raise RoadsightError(f"--budget must be one of {', '.join(BUDGETS)}, not {budget!r}")
    out = Path(out_dir)
    started = time.perf_counter()
    outcomes = run_stages(build_stages(BUDGETS[budget], out, seed, workers), out, force)
    report = write_report(out / "report.html", outcomes, budget=budget, seed=seed,
                          wall_s=time.perf_counter() - started)
    return outcomes, report
