"""DAgger: frames from the learner's states, labels from the expert, aggregated and retrained."""

from __future__ import annotations

import json
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from roadsight.core.errors import RoadsightError


class _SpyExpert:
    """The real expert, remembering every label it gave."""

    def __init__(self) -> None:
        from roadsight.drive.carracing import PurePursuitExpert

        self.expert = PurePursuitExpert()
        self.labels: list[np.ndarray] = []

    def action(self, env) -> np.ndarray:
        label = self.expert.action(env)
        self.labels.append(label.copy())
        return label


def test_labels_under_the_drivers_control_are_the_experts_not_the_executed(
        tmp_path: Path) -> None:
    from roadsight.drive.carracing import collect, drive_episode, make_env
    from roadsight.formats.udacity import read_driving_log

    calls = []

    def hard_right(observation: np.ndarray, env) -> np.ndarray:
        calls.append(observation.shape)
        return np.array([1.0, 0.5, 0.0])

    spy = _SpyExpert()
    stats = collect(tmp_path, seeds=[3], steps=80, expert=spy, recovery=0.0, progress=False,
                    driver=hard_right, reset_driver=lambda: calls.clear())
    log = read_driving_log(tmp_path / "driving_log.csv")
    labels = np.array(spy.labels)
    assert len(calls) == 80 and len(log) == 80
    np.testing.assert_array_equal(log.steering, labels[:, 0])
    np.testing.assert_array_equal(log.throttle, labels[:, 1] - labels[:, 2])
    # The labels are not what ran (always full right) ...
    assert np.mean(labels[:, 0] < 0.99) > 0.5
    # ... and the driver, not the expert, steered: the car left the expert's line.
    env = make_env(max_steps=200)
    own = drive_episode(env, 3, lambda obs, e: spy.expert.action(e), limit=80, max_steps=80)
    env.close()
    assert stats[0].mean_abs_cte > own.mean_abs_cte + 1.0


def test_beta_one_executes_the_expert(tmp_path: Path) -> None:
    from roadsight.drive.carracing import collect

    stats = collect(tmp_path, seeds=[3], steps=60, recovery=0.0, progress=False, beta=1.0,
                    driver=lambda obs, env: np.array([1.0, 0.0, 0.0]))
    assert stats[0].off_road_events == 0 and stats[0].mean_abs_cte < 2.0
    with pytest.raises(RoadsightError, match="beta"):
        collect(tmp_path, seeds=[3], steps=5, beta=1.5, progress=False)


def test_split_seeds_gives_each_iteration_new_tracks() -> None:
    from roadsight.drive.dagger import split_seeds

    assert split_seeds([10, 11, 12, 13, 14], 2) == [[10, 11, 12], [13, 14]]
    with pytest.raises(RoadsightError, match="more seeds"):
        split_seeds([10], 2)


def test_aggregate_keeps_every_row_with_paths_relative_to_the_new_log(tmp_path: Path) -> None:
    from roadsight.drive.dagger import aggregate, next_start
    from roadsight.formats.udacity import DrivingLogRow, read_driving_log, write_driving_log

    for name, hour in (("a", 0), ("b", 5)):
        (tmp_path / name / "IMG").mkdir(parents=True)
        rows = []
        for i in range(3):
            image = f"IMG/center_2024_01_01_{hour:02d}_00_00_{20 * i:03d}.png"
            (tmp_path / name / image).write_bytes(b"")
            rows.append(DrivingLogRow(image, image, image, 0.1 * i, 0.5, 0.0, 10.0))
        write_driving_log(tmp_path / name / "driving_log.csv", rows)
    path = aggregate(tmp_path / "out" / "data", [tmp_path / "a", tmp_path / "b"])
    log = read_driving_log(path)
    assert len(log) == 6 and log.n_recordings == 2
    assert log.center[3] == str(tmp_path / "out" / "data" / "../../b/IMG/"
                                "center_2024_01_01_05_00_00_000.png")
    assert path.read_text().startswith("../../a/IMG/center_2024_01_01_00_00_00_000.png,")
    assert next_start(path) == datetime(2024, 1, 1, 6)


@pytest.mark.slow
def test_dagger_iteration_collects_aggregates_and_retrains(tmp_path: Path) -> None:
    from roadsight.drive.carracing import collect, default_config
    from roadsight.drive.dagger import dagger
    from roadsight.drive.train import train
    from roadsight.formats.udacity import read_driving_log

    collect(tmp_path / "demos", seeds=[3], steps=40, recovery=0.0, progress=False)
    config = default_config()
    config.data = str(tmp_path / "demos")
    config.loop.steps = config.loop.checkpoint_every = 2
    first = train(config, tmp_path / "run", progress=False)
    history = dagger(tmp_path / "demos", first.fit.last_path, [4], 1, tmp_path / "dagger",
                     collect_steps=30, progress=False)
    assert history[0].frames == 70 and Path(history[0].checkpoint).is_file()
    log = read_driving_log(tmp_path / "dagger" / "iter1" / "data" / "driving_log.csv")
    assert log.n_recordings == 2 and len(log) == 70
    saved = json.loads((tmp_path / "dagger" / "dagger.json").read_text())
    assert saved[0]["seeds"] == [4] and saved[0]["driving"]["episodes"] == 1
