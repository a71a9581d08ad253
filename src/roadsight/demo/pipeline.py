"""``roadsight demo``: every stage of the pipeline on the synthetic world, then one report."""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

from roadsight.core.errors import RoadsightError
from roadsight.demo import (
    stages_carracing,
    stages_detection,
    stages_detector,
    stages_drive,
    stages_tracking,
    stages_video,
)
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
    tracking_sequences: int
    tracking_frames: int
    steering_frames: int
    steering_steps: int
    lane_seeds: tuple[int, ...]
    lane_steps: int


BUDGETS = {
    "small": Budget("small", object_frames=300, object_size=(624, 188),
                    detector_preset="synth-cpu-10m", detector_steps=0,
                    # measured in fresh-clone demos on 2 cores, 2026-12-22: 736 s (two
                    # taps + FPN), 630 s with weight averaging on a quieter machine
                    detector_estimate_s=740,
                    tracking_sequences=8, tracking_frames=80,
                    steering_frames=1500, steering_steps=1000,
                    lane_seeds=(1000, 1001, 1002, 1003, 1004), lane_steps=200),
    "full": Budget("full", object_frames=7481, object_size=None,
                   detector_preset="squeezenet-v1", detector_steps=0,
                   detector_estimate_s=6 * 3600, tracking_sequences=21, tracking_frames=300,
                   steering_frames=8035,
                   steering_steps=10000, lane_seeds=tuple(range(1000, 1020)), lane_steps=1000),
}


def build_stages(budget: Budget, out_dir: Path, seed: int, workers: int) -> list[Stage]:
    """The stage list; later stages read earlier stages' folders under ``out_dir``.

    Each stage's ``config`` names every input that changes its output (``workers`` changes
    only the speed), and ``needs`` the stages whose folders it reads: the runner's cache key.
    """
    kitti = out_dir / "synth-object" / "kitti"
    checkpoint = out_dir / "detector-train" / "run" / "checkpoints"

    steering_log = out_dir / "synth-steering" / "log" / "driving_log.csv"

    def best_steering() -> tuple[Path, str]:
        summary = json.loads((out_dir / "steering-table" / "stage.json").read_text())["summary"]
        return Path(summary["best_checkpoint"]), summary["best"]

    def video_checkpoint() -> Path:
        summary = json.loads((out_dir / "video-lstm" / "stage.json").read_text())["summary"]
        return Path(summary["checkpoint"])

    def best_checkpoint() -> Path:
        best = checkpoint / "best.pt"
        return best if best.exists() else checkpoint / "last.pt"

    object_size = list(budget.object_size) if budget.object_size else None
    carracing = stages_carracing.BUDGETS[budget.name]
    return [
        Stage("synth-object", "synthesise KITTI object frames",
              lambda f: stages_detection.synth_object(f, budget.object_frames, seed, workers,
                                                      budget.object_size),
              estimate_s=budget.object_frames / 5,
              config={"seed": seed, "frames": budget.object_frames, "size": object_size}),
        Stage("simulated-detector", "evaluate a simulated detector with the KITTI protocol",
              lambda f: stages_detection.simulated_detector_eval(f, kitti, seed),
              estimate_s=5, config={"seed": seed}, needs=("synth-object",)),
        Stage("detector-train", f"train the detector ({budget.detector_preset})",
              lambda f: stages_detector.train_detector(f, kitti, budget.detector_preset,
                                                       budget.detector_steps, seed),
              estimate_s=budget.detector_estimate_s,
              config={"seed": seed, "preset": budget.detector_preset,
                      "steps": budget.detector_steps},
              needs=("synth-object",)),
        Stage("detector-eval", "evaluate, draw and export the detector (ONNX parity)",
              lambda f: stages_detector.evaluate_detector(f, kitti, best_checkpoint()),
              estimate_s=60, needs=("synth-object", "detector-train")),
        Stage("synth-tracking", "synthesise KITTI tracking sequences",
              lambda f: stages_tracking.synth_tracking(
                  f, budget.tracking_sequences, budget.tracking_frames, seed, workers,
                  budget.object_size),
              estimate_s=budget.tracking_sequences * budget.tracking_frames / 5,
              config={"seed": seed, "sequences": budget.tracking_sequences,
                      "frames": budget.tracking_frames, "size": object_size}),
        Stage("video-lstm", "train the F&D temporal detector and compare it with Base",
              lambda f: stages_video.train_and_compare(
                  f, out_dir / "synth-tracking" / "kitti" / "training", best_checkpoint(),
                  seed),
              estimate_s=300,
              config={"seed": seed, "preset": stages_video.PRESET,
                      "steps": stages_video.STEPS},
              needs=("synth-tracking", "detector-train")),
        Stage("tracking", "SORT vs our tracker on the detector's and the F&D model's output",
              lambda f: stages_tracking.tracking_eval(
                  f, out_dir / "synth-tracking" / "kitti" / "training", best_checkpoint(),
                  video_checkpoint(), seed),
              estimate_s=150, config={"seed": seed},
              needs=("synth-tracking", "detector-train", "video-lstm")),
        Stage("synth-steering", "record a synthetic drive as a Udacity log",
              lambda f: stages_drive.synth_steering(f, budget.steering_frames, seed, workers),
              estimate_s=budget.steering_frames / 15,
              config={"seed": seed, "frames": budget.steering_frames}),
        Stage("steering-table", "train and score the seven steering architectures",
              lambda f: stages_drive.steering_table(f, steering_log, budget.steering_steps,
                                                    seed),
              estimate_s=budget.steering_steps * 7 / 25,
              config={"seed": seed, "steps": budget.steering_steps,
                      "side_offset": stages_drive.SIDE_OFFSET},
              needs=("synth-steering",)),
        Stage("lane-keeping", "drive unseen synthetic roads in closed loop",
              lambda f: stages_drive.lane_keeping(f, *best_steering(), list(budget.lane_seeds),
                                                  budget.lane_steps),
              estimate_s=len(budget.lane_seeds) * budget.lane_steps / 15,
              config={"roads": list(budget.lane_seeds), "steps": budget.lane_steps},
              needs=("steering-table",)),
        Stage("carracing", "drive CarRacing-v3 in closed loop on held-out tracks",
              lambda f: stages_carracing.closed_loop(f, seed, carracing),
              estimate_s=carracing.estimate_s,
              config={"seed": seed, **dataclasses.asdict(carracing)}),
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
