"""``roadsight demo``: every stage of the pipeline on the synthetic world, then one report."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from roadsight.core.errors import RoadsightError
from roadsight.demo import stages_detection, stages_detector
from roadsight.demo.report import write_report
from roadsight.demo.runner import Stage, StageOutcome, run_stages


@dataclass(frozen=True)
class Budget:
    """How much work each stage does; ``small`` fits 30 minutes on 2 CPU cores."""

    name: str
    object_frames: int
    object_size: tuple[int, int] | None  # camera (width, height); None = KITTI's 1242x375
    detector_preset: str
    detector_steps: int
    detector_estimate_s: float


BUDGETS = {
    "small": Budget("small", object_frames=300, object_size=(624, 188),
                    detector_preset="synth-cpu-10m", detector_steps=0, detector_estimate_s=600),
    "full": Budget("full", object_frames=7481, object_size=None,
                   detector_preset="squeezenet-v1", detector_steps=0,
                   detector_estimate_s=6 * 3600),
}


def build_stages(budget: Budget, out_dir: Path, seed: int, workers: int) -> list[Stage]:
    """The stage list; later stages read earlier stages' folders under ``out_dir``."""
    kitti = out_dir / "synth-object" / "kitti"
    checkpoint = out_dir / "detector-train" / "run" / "checkpoints"

    def best_checkpoint() -> Path:
        best = checkpoint / "best.pt"
        return best if best.exists() else checkpoint / "last.pt"

    return [
        Stage("synth-object", "synthesise KITTI object frames",
              lambda f: stages_detection.synth_object(f, budget.object_frames, seed, workers,
                                                      budget.object_size),
              estimate_s=budget.object_frames / 5),
        Stage("simulated-detector", "evaluate a simulated detector with the KITTI protocol",
              lambda f: stages_detection.simulated_detector_eval(f, kitti, seed),
              estimate_s=5),
        Stage("detector-train", f"train the detector ({budget.detector_preset})",
              lambda f: stages_detector.train_detector(f, kitti, budget.detector_preset,
                                                       budget.detector_steps, seed),
              estimate_s=budget.detector_estimate_s),
        Stage("detector-eval", "evaluate, draw and export the detector (ONNX parity)",
              lambda f: stages_detector.evaluate_detector(f, kitti, best_checkpoint()),
              estimate_s=60),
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
