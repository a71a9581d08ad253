"""Tracker speed on KITTI-density scenes: association + filter update time per frame.

The scene is synthetic on purpose: the cost of a tracker depends on how many objects and
detections it juggles, not on what they look like, and a generated scene lets us pick the
density (KITTI frames hold 20-40 objects in busy sequences) and run it anywhere.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from roadsight.track.runner import build_tracker


@dataclass(frozen=True)
class TrackerSpeed:
    """Best-of-three timing; ``cpu_seconds`` (process time) is what a busy machine does not
    inflate, ``seconds`` (wall) is what a user waits."""

    tracker: str
    objects: int
    frames: int
    seconds: float
    cpu_seconds: float

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds

    @property
    def cpu_frames_per_second(self) -> float:
        return self.frames / self.cpu_seconds

    @property
    def ms_per_frame(self) -> float:
        return 1000.0 * self.seconds / self.frames


def busy_scene(n_objects: int, n_frames: int, seed: int = 0,
               ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per frame (boxes, scores, classes): objects drifting across a 1242x375 image, 5% jitter,
    10% of detections missing and a few low-score false positives."""
    rng = np.random.default_rng(seed)
    start = rng.uniform([0, 150], [1150, 250], (n_objects, 2))
    velocity = rng.normal(0, 3, (n_objects, 2))
    size = rng.uniform([30, 30], [150, 120], (n_objects, 2))
    classes = rng.choice(np.asarray(["Car", "Pedestrian"], "<U14"), n_objects, p=[0.8, 0.2])
    frames = []
    for t in range(n_frames):
        corner = start + velocity * t + rng.normal(0, 0.05, (n_objects, 2)) * size
        seen = rng.random(n_objects) > 0.1
        n_fp = int(rng.integers(0, 4))
        fp = rng.uniform([0, 100], [1100, 300], (n_fp, 2))
        boxes = np.concatenate([np.concatenate([corner, corner + size], 1)[seen],
                                np.concatenate([fp, fp + 50], 1)])
        scores = np.concatenate([rng.uniform(0.3, 1.0, seen.sum()), rng.uniform(0.1, 0.6, n_fp)])
        frames.append((boxes, scores, np.concatenate([classes[seen], np.full(n_fp, "Car")])))
    return frames


def measure_tracker(name: str, n_objects: int = 30, n_frames: int = 1000,
                    seed: int = 0) -> TrackerSpeed:
    """Wall and CPU time of ``update`` alone (scene generated beforehand), best of three runs.

    Single-threaded numpy work: run it with one BLAS/OpenMP thread for a one-core figure.
    """
    frames = busy_scene(n_objects, n_frames, seed)
    tracker = build_tracker(name)
    best_wall = best_cpu = float("inf")
    for _ in range(3):
        tracker.reset()
        wall, cpu = time.perf_counter(), time.process_time()
        for boxes, scores, classes in frames:
            tracker.update(boxes, scores, classes)
        best_cpu = min(best_cpu, time.process_time() - cpu)
        best_wall = min(best_wall, time.perf_counter() - wall)
    return TrackerSpeed(name, n_objects, n_frames, best_wall, best_cpu)
