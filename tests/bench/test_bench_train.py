"""``roadsight bench train``: the scaling table from real training runs (tiny, CPU)."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from roadsight.bench.train_scaling import ScalingRow, table
from roadsight.cli.main import main_group


def test_table_states_wall_and_cpu_speed_ups_against_the_first_row() -> None:
    rows = [ScalingRow(1, 1, 2.0, 2.0, 1.0, 30.0), ScalingRow(2, 1, 1.25, 3.2, 1.0, 25.0)]
    text = table(rows, (0.5, 1.5))
    two = text.splitlines()[2].split()
    assert two[:3] == ["2", "x", "1"]
    assert "1.60x" in two  # wall clock: 2.0 / 1.25 s per step
    assert "2.00x" in two  # CPU-bound: 2 processes x (1.0 / 1.0 CPU s per step)
    assert "load average 0.50 before, 1.50 after" in text


def test_bad_process_list_is_refused() -> None:
    run = CliRunner().invoke(main_group, ["bench", "train", "--processes", "1,x"])
    assert run.exit_code == 2 and "not a list of process counts" in run.output


@pytest.mark.slow
def test_bench_train_times_one_and_two_processes() -> None:
    run = CliRunner().invoke(main_group, ["bench", "train", "--steps", "4", "--input-size",
                                          "96x48", "--frames", "4", "--batch-size", "2"])
    assert run.exit_code == 0, run.output
    lines = [line.split() for line in run.output.splitlines()]
    assert [line[:3] for line in lines if line[1:2] == ["x"]] == [["1", "x", "1"],
                                                                 ["2", "x", "1"]]
