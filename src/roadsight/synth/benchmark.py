"""How fast the world renders: object frames per second at KITTI resolution on one core."""

from __future__ import annotations

import os
import platform
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from roadsight.formats.kitti_object import write_labels
from roadsight.synth.camera import Camera
from roadsight.synth.object_set import ObjectFrame, object_frame
from roadsight.synth.png import write_png
from roadsight.synth.shapes import build_all_prototypes
from roadsight.synth.write_behind import write_behind

BAR_FPS = 10.0  # the bar: object frames per second at 1242x375 on one core


@dataclass(frozen=True)
class SynthBenchmark:
    """Frames per second of generating (scene, render, labels) and of also writing them.

    Wall-clock figures are what a user waits for, but only on a quiet machine; CPU figures
    (frames per CPU-second of this process) are what one core does, far less distorted by
    whatever else runs beside it. The one-core figure of generating and writing is timed
    on one thread: with the writer thread beside it, two threads share the cores (often two
    hyperthreads of one) and each one's CPU time swells.
    """

    frames: int
    width: int
    height: int
    generate_fps: float  # wall clock, all frames
    generate_cpu_fps: float  # this process's CPU time, all frames
    median_cpu_fps: float  # 1 / median CPU time of one frame: robust to load spikes
    serial_fps: float  # generate + PNG + label file on one thread, wall clock
    serial_cpu_fps: float  # the same per CPU-second: the one-core figure
    write_fps: float  # generate + write with the writer thread, wall clock

    def table(self) -> str:
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        verdict = "met" if self.serial_cpu_fps >= BAR_FPS else "NOT met"
        return "\n".join([
            f"synthetic world, object frames {self.width}x{self.height}, one process, "
            f"{self.frames} frames ({platform.machine()}, {os.cpu_count()} cores, "
            f"load average {load:.1f})",
            f"  generate (scene + render + labels):   {self.generate_fps:6.1f} frames/s wall, "
            f"{self.generate_cpu_fps:6.1f} frames/CPU-s, {self.median_cpu_fps:6.1f} "
            "frames/CPU-s (median frame)",
            f"  generate + write PNG and label:       {self.serial_fps:6.1f} frames/s wall, "
            f"{self.serial_cpu_fps:6.1f} frames/CPU-s (one thread: one core)",
            f"  the same with a writer thread:        {self.write_fps:6.1f} frames/s wall (PNG "
            "and fsync beside the next render, as `data synth object` runs)",
            f"  bar: >= {BAR_FPS:g} frames/s generated and written on one core: the wall figure "
            "on a quiet machine; on a loaded one the frames/CPU-s, which other processes "
            f"distort least ({verdict} per CPU-second)",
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
            write_png(Path(tmp) / f"{i:06d}.png", frame.image)
            write_labels(Path(tmp) / f"{i:06d}.txt", frame.labels)

        start, cpu = time.perf_counter(), time.process_time()
        for i in range(frames):
            write((i, object_frame(seed, i, camera)))
        serial_wall, serial_cpu = time.perf_counter() - start, time.process_time() - cpu
        start = time.perf_counter()
        # As ``data synth object`` writes: the writer thread overlaps the next frame's render.
        for _ in write_behind(((i, object_frame(seed, i, camera)) for i in range(frames)), write):
            pass
        write_wall = time.perf_counter() - start
    return SynthBenchmark(frames, camera.width, camera.height, frames / gen_wall,
                          frames / sum(per_frame), 1.0 / statistics.median(per_frame),
                          frames / serial_wall, frames / serial_cpu, frames / write_wall)
