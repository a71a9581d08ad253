"""DAgger (Ross et al., 2011) for CarRacing: train on the states the *model* visits.

Behaviour cloning only ever sees the expert's states; once the model drifts it is somewhere
no label covers and the errors compound (the Base CNN trained on expert tracks left the road
about 4 times per episode). Each DAgger iteration lets the current model drive new training
tracks while the privileged expert labels every frame it sees (pure pursuit needs only the
car pose and the centre line, so it can label any state, also one the expert would never
reach), aggregates those frames with all earlier data and retrains on the union.

Layout under ``out``: ``iterK/demos`` (the frames the model visited, the expert's labels),
``iterK/data/driving_log.csv`` (the aggregate: every earlier row plus these, image paths
relative to that folder) and ``iterK/run`` (the model trained on it).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np

from roadsight.core.atomic import atomic_write_text
from roadsight.core.checkpoint import load_checkpoint
from roadsight.core.config import config_from_dict
from roadsight.core.errors import RoadsightError
from roadsight.drive.carracing import collect, model_policy, summarize
from roadsight.drive.config import DriveConfig
from roadsight.formats.udacity import DrivingLogRow, read_steering_log, write_driving_log

_EPOCH = datetime(1970, 1, 1)


@dataclass
class DaggerIteration:
    """One iteration: who drove, on which tracks, how well, and what was trained."""

    iteration: int
    seeds: list[int]
    driven_by: str  # checkpoint that drove (and was scored on) these tracks
    driving: dict[str, float]  # summarize() of the driver's own episodes here
    frames: int  # rows in the aggregate after this iteration
    checkpoint: str  # the model trained on the aggregate
    test_mae: float | None  # its open-loop steering MAE on the aggregate's test block


def aggregate(out_dir: str | Path, sources: list[str | Path]) -> Path:
    """One ``driving_log.csv`` in ``out_dir`` with every row of ``sources`` (folders or csv
    files), in order, image paths rewritten relative to ``out_dir``: no image is copied."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    base = os.path.abspath(out_dir)

    def moved(path: str) -> str:
        return os.path.relpath(os.path.abspath(path), base)

    rows: list[DrivingLogRow] = []
    for source in sources:
        for row in read_steering_log(source).rows():
            rows.append(dataclasses.replace(row, center=moved(row.center),
                                            left=moved(row.left), right=moved(row.right)))
    write_driving_log(out_dir / "driving_log.csv", rows)
    return out_dir / "driving_log.csv"


def next_start(data: str | Path) -> datetime:
    """The first timestamp for new recordings: an hour after the log's last frame, so that
    they form new recordings and never reuse an existing image name."""
    stamps = read_steering_log(data).timestamp
    if np.all(np.isnan(stamps)):
        return datetime(2024, 1, 1)
    last = _EPOCH + timedelta(seconds=float(np.nanmax(stamps)))
    return last.replace(minute=0, second=0, microsecond=0) + timedelta(hours=1)


def split_seeds(seeds: list[int], iterations: int) -> list[list[int]]:
    """New tracks every iteration: ``seeds`` in ``iterations`` consecutive, near-equal parts."""
    if iterations < 1:
        raise RoadsightError(f"iterations must be at least 1, not {iterations}")
    if len(seeds) < iterations:
        raise RoadsightError(f"{len(seeds)} seeds cannot give each of {iterations} "
                             "iterations its own tracks; pass more seeds")
    return [part.tolist() for part in np.array_split(np.array(seeds), iterations)]


def dagger(data: str | Path, model_path: str | Path, seeds: list[int], iterations: int,
           out: str | Path, steps: int | None = None, collect_steps: int = 1000,
           beta: float = 0.0, seed: int = 0, threads: int | None = 1,
           progress: bool = True) -> list[DaggerIteration]:
    """Run ``iterations`` DAgger iterations from the model at ``model_path`` (trained on
    ``data``); each retrains from scratch with that checkpoint's config (``steps`` optimizer
    steps if given). Writes ``out/dagger.json``; returns one record per iteration."""
    from roadsight import load
    from roadsight.drive.train import train

    out = Path(out)
    parts = split_seeds(seeds, iterations)
    config = config_from_dict(DriveConfig, load_checkpoint(model_path, "drive")["config"])
    if threads is not None:
        config = dataclasses.replace(config, threads=threads)
    if steps is not None:
        config = dataclasses.replace(config, loop=dataclasses.replace(config.loop, steps=steps))
    current, previous = Path(model_path), Path(data)
    history: list[DaggerIteration] = []
    for k, part in enumerate(parts, start=1):
        folder = out / f"iter{k}"
        model = load(current)
        stats = collect(folder / "demos", part, steps=collect_steps, recovery=0.0,
                        seed=seed + k, progress=progress, driver=model_policy(model),
                        reset_driver=model.reset, beta=beta, start=next_start(previous))
        log_path = aggregate(folder / "data", [previous, folder / "demos"])
        result = train(dataclasses.replace(config, data=str(folder / "data")), folder / "run",
                       progress=progress)
        history.append(DaggerIteration(
            iteration=k, seeds=part, driven_by=str(current), driving=summarize(stats),
            frames=len(read_steering_log(log_path)), checkpoint=str(result.fit.last_path),
            test_mae=None if result.test is None else result.test.steering.mae))
        atomic_write_text(out / "dagger.json", json.dumps(
            [dataclasses.asdict(h) for h in history], indent=2) + "\n")
        current, previous = result.fit.last_path, folder / "data"
    return history
