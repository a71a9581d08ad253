"""How fast the world renders: object frames per second at KITTI resolution on one core."""

from __future__ import annotations

import os
import platform
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from roadsight.formats.kitti_object import write_image, write_labels
from roadsight.synth.camera import Camera
from roadsight.synth.object_set import ObjectFrame, object_frame
from roadsight.synth.shapes import build_all_prototypes
from roadsight.synth.write_behind import write_behind


@dataclass(frozen=True)
class SynthBenchmark:
    """Frames per second of generating (scene, render, labels) and of also writing them."""

    frames: int
    width: int
    height: int
    generate_fps: float  # wall clock, all frames
    generate_cpu_fps: float  # this process's CPU time, all frames
    median_cpu_fps: float  # 1 / median CPU time of one frame: robust to load spikes
    write_fps: float  # generate + PNG + label file, wall clock (writes on a second thread)

    def table(self) -> str:
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        return "\n".join([
            f"synthetic world, object frames {self.width}x{self.height}, one process, "
            f"{self.frames} frames ({platform.machine()}, {os.cpu_count()} cores, "
            f"load average {load:.1f})",
            f"  generate (scene + render + labels): {self.generate_fps:6.1f} frames/s wall, "
            f"{self.generate_cpu_fps:6.1f} frames/s CPU, {self.median_cpu_fps:6.1f} frames/s "
            "CPU (median frame)",
            f"  generate + write PNG and label:     {self.write_fps:6.1f} frames/s wall "
            "(PNG and fsync on a writer thread, as `data synth object` runs)",
        ])


def benchmark(frames: int = 20, seed: int = 0, camera: Camera | None = None) -> SynthBenchmark:
    """Time ``frames`` object frames in steady state.

    Steady state: the prototype meshes of all road users are built first (a long run builds
    them once in its first frames), then one warm-up frame fills the remaining caches. CPU
    time is reported beside wall time because other processes on the machine inflate the
    latter.
    """
    camera = camera or Camera.kitti()
    build_all_prototypes()
    object_frame(seed, frames + 1, camera)
    per_frame = []
    wall = time.perf_counter()
    for i in range(frames):
        cpu = time.process_time()
        object_frame(seed, i, camera)
        per_frame.append(time.process_time() - cpu)
    gen_wall = time.perf_counter() - wall
    with tempfile.TemporaryDirectory() as tmp:
        def write(job: tuple[int, ObjectFrame]) -> None:
            i, frame = job
            write_image(Path(tmp) / f"{i:06d}.png", frame.image)
            write_labels(Path(tmp) / f"{i:06d}.txt", frame.labels)

        start = time.perf_counter()
        # As ``data synth object`` writes: the writer thread overlaps the next frame's render.
        for _ in write_behind(((i, object_frame(seed, i, camera)) for i in range(frames)), write):
            pass
        write_wall = time.perf_counter() - start
    return SynthBenchmark(frames, camera.width, camera.height, frames / gen_wall,
                          frames / sum(per_frame), 1.0 / statistics.median(per_frame),
                          frames / write_wall)
