"""``roadsight bench track``: both trackers timed on the same busy scene, wall and CPU time."""

from __future__ import annotations

import re

import numpy as np
from click.testing import CliRunner

from roadsight.cli.main import main_group
from roadsight.track.bench import busy_scene, measure_tracker


def test_busy_scene_has_the_requested_density() -> None:
    frames = busy_scene(30, 50, seed=1)
    seen = [len(boxes) for boxes, _, _ in frames]
    # 10% missed, up to 3 false positives per frame
    assert 22 <= np.mean(seen) <= 32
    boxes, scores, classes = frames[0]
    assert boxes.shape[1] == 4 and len(scores) == len(classes) == len(boxes)


def test_speed_reports_wall_and_cpu_rates_of_the_same_run() -> None:
    speed = measure_tracker("bytetrack", n_objects=5, n_frames=20)
    assert speed.frames == 20 and speed.seconds > 0 and speed.cpu_seconds > 0
    assert speed.cpu_frames_per_second == 20 / speed.cpu_seconds


def test_bench_command_prints_both_trackers_with_cpu_time() -> None:
    run = CliRunner().invoke(main_group, ["bench", "track", "--objects", "5", "--frames", "20"])
    assert run.exit_code == 0, run.output
    lines = run.output.strip().splitlines()
    assert [line.split()[0] for line in lines] == ["sort", "bytetrack"]
    for line in lines:
        assert re.search(r"\d+ frames/s wall, \d+ frames/s CPU time$", line), line
