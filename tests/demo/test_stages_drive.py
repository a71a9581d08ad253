"""The demo's steering stages on a tiny budget: the table's rows, its baseline and its best
checkpoint, the demo's side-camera offset, and the closed-loop table's two drivers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from roadsight.demo.runner import StageOutcome
from roadsight.demo.stages_drive import SIDE_OFFSET, lane_keeping, steering_table
from roadsight.drive.models import TABLE_ROWS
from roadsight.formats.udacity import read_driving_log
from roadsight.report.html import Report

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def table(tmp_path_factory: pytest.TempPathFactory, write_bar_log) -> tuple[Path, Path, dict]:
    log = write_bar_log(tmp_path_factory.mktemp("log"), 60)
    folder = tmp_path_factory.mktemp("stage")
    return log, folder, steering_table(folder, log, steps=2, seed=0)


def test_steering_table_scores_the_seven_rows_next_to_always_zero(table) -> None:
    log, folder, summary = table
    json.dumps(summary)  # the runner stores it in stage.json
    assert [r[0] for r in summary["rows"]] == [row[0] for row in TABLE_ROWS]
    assert [r[4:] for r in summary["rows"]] == [list(row[3:]) for row in TABLE_ROWS]
    # The held-out block is the log's last 20 %; always-0's MAE is the mean |label| there.
    steering = np.asarray(read_driving_log(log).steering)
    held_out = steering[-summary["frames"]:]
    assert summary["frames"] == 12
    assert summary["zero"][0] == pytest.approx(np.abs(held_out).mean(), rel=1e-6)
    best = min(summary["rows"], key=lambda r: r[1])
    assert summary["best"] == best[0]
    assert Path(summary["best_checkpoint"]).is_file()
    assert summary["best_checkpoint"].startswith(str(folder))


def test_steering_table_trains_with_the_demos_side_camera_offset(table) -> None:
    _, folder, _ = table
    config = yaml.safe_load((folder / "runs" / "base-cnn" / "config.yaml").read_text())
    assert config["sequences"]["augment"]["side_offset"] == SIDE_OFFSET
    assert config["loop"]["steps"] == 2


def test_steering_table_report_section_lists_every_row(table) -> None:
    from roadsight.demo.report import _steering_table

    _, folder, summary = table
    report = Report("t")
    _steering_table(report, StageOutcome("steering-table", "steering", 1.0, False, summary,
                                         folder))
    page = report.render()
    assert page.count("<tr>") == 1 + len(TABLE_ROWS)
    assert f"Always-0 predictor: MAE {summary['zero'][0]:.4f}" in page


def test_lane_keeping_drives_the_model_and_the_expert_on_the_same_roads(table) -> None:
    _, _, summary = table
    result = lane_keeping(Path("unused"), Path(summary["best_checkpoint"]), summary["best"],
                          seeds=[5], steps=6)
    json.dumps(result)
    assert [r[0] for r in result["rows"]] == [summary["best"], "expert"]
    assert [r[1] for r in result["rows"]] == [1, 1]
    assert result["seeds"] == [5] and result["steps"] == 6
    for _, _, km, departures_per_km, offset in result["rows"]:
        assert km > 0 and departures_per_km >= 0 and offset >= 0
