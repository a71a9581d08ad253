"""Closed loop: the CarRacing harness and the synthetic-world lane keeping measure driving."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from roadsight.core.config import config_to_dict, load_config
from roadsight.core.errors import RoadsightError
from roadsight.drive.config import DriveConfig
from roadsight.drive.models import ModelConfig, build_model

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "drive"


def test_carracing_preset_matches_the_code_defaults() -> None:
    from roadsight.drive.carracing import default_config

    assert config_to_dict(load_config(DriveConfig, CONFIGS / "carracing.yaml")) == \
        config_to_dict(default_config())


@pytest.mark.parametrize("name", ["sim.yaml", "real_road.yaml", "carracing.yaml"])
def test_presets_load(name: str) -> None:
    config = load_config(DriveConfig, CONFIGS / name)
    assert config.sequences.sequences == 4 and config.sequences.frames == 10


def test_seed_ranges() -> None:
    from roadsight.drive.carracing import parse_seeds

    assert parse_seeds("1000-1003,7") == [1000, 1001, 1002, 1003, 7]
    with pytest.raises(RoadsightError):
        parse_seeds("a-b")


def test_cross_track_error_of_a_square_track() -> None:
    from roadsight.drive.carracing import cross_track_error

    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    distance, index = cross_track_error(square, np.array([5.0, 2.0]))
    assert distance == pytest.approx(2.0) and index == 0


def test_expert_stays_on_the_carracing_track_and_collects_a_log(tmp_path: Path) -> None:
    from roadsight.drive.carracing import collect
    from roadsight.formats.udacity import read_driving_log

    stats = collect(tmp_path, seeds=[3], steps=60, recovery=0.0, progress=False)
    assert stats[0].off_road_events == 0 and stats[0].completion > 0.02
    log = read_driving_log(tmp_path / "driving_log.csv")
    assert len(log) == 60 and log.n_recordings == 1
    assert np.abs(log.steering).max() <= 1 and log.steering.std() > 0


@pytest.mark.parametrize("steps", [0, -3])
def test_collect_refuses_zero_steps_before_creating_anything(steps: int, tmp_path: Path) -> None:
    from roadsight.drive.carracing import collect

    with pytest.raises(RoadsightError, match="at least 1"):
        collect(tmp_path / "out", seeds=[3], steps=steps, progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_model_drives_carracing_from_pixels() -> None:
    from roadsight.drive.carracing import default_config, drive_episode, make_env, model_policy
    from roadsight.drive.train import resolve_config

    model = build_model(resolve_config(default_config()).model).eval()
    env = make_env(max_steps=200)
    stats = drive_episode(env, 1000, model_policy(model), limit=40, max_steps=40)
    env.close()
    assert stats.steps == 40 and np.isfinite(stats.return_at_limit)
    assert 0 <= stats.autonomy <= 100


def test_world_expert_keeps_its_lane_and_a_model_runs_in_closed_loop() -> None:
    from roadsight.drive.synth_loop import drive_lane, expert_driver, model_driver

    expert = drive_lane(901, *expert_driver(), steps=15)
    assert expert.departures == 0 and expert.mean_abs_offset_m < 0.5
    assert expert.distance_m == pytest.approx(15 * 0.1 * 15 * 0.44704, rel=0.2)
    model = build_model(ModelConfig(hidden=8)).eval()
    run = drive_lane(901, *model_driver(model), steps=5)
    assert run.steps == 5 and np.isfinite(run.mean_abs_offset_m)


def test_a_car_that_makes_no_progress_is_an_intervention() -> None:
    from roadsight.drive.carracing import STALL_INTERVENTION_STEPS, drive_episode, make_env

    env = make_env(max_steps=400)
    stats = drive_episode(env, 3, lambda obs, e: np.zeros(3), limit=250, max_steps=250)
    env.close()
    # Standing still on the road: never off it, yet reset every 2 s without a new tile.
    assert stats.off_road_events == 0
    assert stats.interventions == 250 // STALL_INTERVENTION_STEPS


def test_bar_window_shows_the_speedometer_and_hides_the_rest_of_the_dashboard() -> None:
    import torch

    from roadsight.drive.backbones import BackboneConfig, SimulatorCNN

    cnn = SimulatorCNN(BackboneConfig(crop_top=0.0, crop_bottom=0.125, input_size=(96, 96),
                                      bar_window=(0.125, 0.25)))
    x = cnn.crop_resize(torch.ones(1, 3, 96, 96))
    assert x.shape[-2:] == (96, 96)  # the bottom rows stay
    assert x[..., :84, :].min() == 1  # the road view is untouched
    assert x[..., 84:, 12:24].min() == 1 and x[..., 84:, 72:84].min() == 1  # window, mirror
    assert x[..., 84:, :12].max() == 0 and x[..., 84:, 24:72].max() == 0  # steering etc.
