"""The steering world: bicycle model signs, lane following, departure, Udacity recordings."""

from __future__ import annotations

import numpy as np
import pytest

from roadsight.core.errors import RoadsightError
from roadsight.formats.udacity import read_driving_log
from roadsight.synth.drive_world import MAX_SPEED, SteeringWorld
from roadsight.synth.steering_set import simulate_drive, write_steering_set


@pytest.fixture(scope="module")
def world() -> SteeringWorld:
    return SteeringWorld(seed=4, length=1200.0)


def test_positive_steering_turns_right(world):
    world.reset(s=0.0)
    for _ in range(10):
        state = world.step(0.5, 0.0)
    assert state.heading_error > 0.05
    assert state.lateral_offset > 0.0


def test_expert_keeps_the_lane_and_zero_steering_leaves_it_on_a_bend(world):
    world.reset(s=0.0)
    for _ in range(500):
        state = world.step(world.expert_steering(), 0.2)
        assert not state.departed
    assert state.distance > 300
    # Find a bend, then let go of the wheel there: the car leaves its lane.
    bend = float(world.road.s[np.argmax(np.abs(world.road.curvature) > 1 / 150)])
    world.reset(s=bend - 10.0, speed=10.0)
    departed = False
    for _ in range(120):
        departed = world.step(0.0, 0.0).departed
        if departed:
            break
    assert departed


def test_render_center_is_a_udacity_sized_rgb_image(world):
    world.reset(s=20.0)
    image = world.render_center()
    assert image.shape == (160, 320, 3) and image.dtype == np.uint8
    assert image[:40].mean(axis=(0, 1))[2] > image[-30:].mean(axis=(0, 1))[2] - 40  # sky above
    left, right = world.render("left"), world.render("right")
    assert not np.array_equal(left, right)


def test_step_rejects_non_finite_commands(world):
    with pytest.raises(RoadsightError):
        world.step(float("nan"), 0.0)


def test_recorded_drive_has_drift_recoveries_and_speed_changes(world):
    steps = simulate_drive(world, 600, np.random.default_rng(1))
    steering = np.array([s.steering for s in steps])
    speed = np.array([s.speed_mph for s in steps])
    assert np.abs(steering).max() <= 1.0 and np.abs(steering).max() > 0.1
    assert steering.std() > 0.02
    assert speed.max() - speed.min() > 5 and speed.max() <= MAX_SPEED / 0.44704 + 1e-6
    assert any(s.brake > 0 for s in steps) and any(s.throttle > 0 for s in steps)


def test_steering_set_reads_back_with_three_cameras(tmp_path):
    csv = write_steering_set(tmp_path, frames=6, seed=2)
    log = read_driving_log(csv)
    assert len(log) == 6 and log.n_recordings == 1
    rows = log.rows()
    from PIL import Image

    for row in rows[:2]:
        for path in (row.center, row.left, row.right):
            with Image.open(path) as img:
                assert img.size == (320, 160) and img.format == "JPEG"
    assert all(-1 <= r.steering <= 1 for r in rows)
