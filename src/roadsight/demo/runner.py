"""Stages with cached outputs and a progress line that shows the time left.

Each stage writes into its own folder under the demo run and finishes by writing
``stage.json`` (its summary and wall time). A stage whose ``stage.json`` exists is skipped on a
rerun unless ``force`` is set, so an interrupted demo picks up where it stopped.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from roadsight.core.atomic import atomic_write_text


@dataclass
class Stage:
    """One step of the pipeline; ``estimate_s`` is its expected wall time for the ETA."""

    name: str
    title: str
    run: Callable[[Path], dict[str, Any]]
    estimate_s: float


@dataclass
class StageOutcome:
    name: str
    title: str
    seconds: float
    cached: bool
    summary: dict[str, Any]
    folder: Path


def run_stages(stages: list[Stage], out_dir: Path, force: bool = False,
               echo: Callable[[str], None] | None = None) -> list[StageOutcome]:
    """Run ``stages`` in order, skipping those already done; returns their outcomes."""
    echo = echo or (lambda text: print(text, file=sys.stderr, flush=True))
    outcomes = []
    started = time.perf_counter()
    remaining = sum(stage.estimate_s for stage in stages)
    for index, stage in enumerate(stages, 1):
        folder = out_dir / stage.name
        marker = folder / "stage.json"
        eta = time.strftime("%M:%S", time.gmtime(remaining))
        if marker.exists() and not force:
            saved = json.loads(marker.read_text(encoding="utf-8"))
            echo(f"[{index}/{len(stages)}] {stage.title}: done before, skipped")
            outcomes.append(StageOutcome(stage.name, stage.title, saved["seconds"], True,
                                         saved["summary"], folder))
            remaining -= stage.estimate_s
            continue
        echo(f"[{index}/{len(stages)}] {stage.title} (about {eta} left in the demo)")
        if folder.exists():
            shutil.rmtree(folder)  # a half-done stage from an interrupted run
        folder.mkdir(parents=True)
        t0 = time.perf_counter()
        summary = stage.run(folder)
        seconds = time.perf_counter() - t0
        atomic_write_text(marker, json.dumps({"seconds": seconds, "summary": summary},
                                             indent=1))
        outcomes.append(StageOutcome(stage.name, stage.title, seconds, False, summary, folder))
        remaining -= stage.estimate_s
        echo(f"      {stage.title}: {seconds:.1f} s "
             f"(demo so far {time.perf_counter() - started:.0f} s)")
    return outcomes
