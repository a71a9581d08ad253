"""``roadsight bench detect``: the table's ratios, and one real (slow) run."""

from __future__ import annotations

import re

import pytest
from click.testing import CliRunner

from roadsight.cli.main import main_group
from roadsight.detect.bench import BenchRow, format_rows


def test_ratios_are_to_the_peer_onnxruntime_latency_and_missing_peers_are_reported() -> None:
    rows = [BenchRow("squeezenet-v1", 2.0, 60.0, 20.0, 10.0),
            BenchRow("torchvision ssdlite320_mobilenet_v3_large", 3.4, 80.0, 40.0),
            BenchRow("ultralytics yolo11n", 0.0, None, None, note="not installed")]
    table = format_rows(rows)
    assert re.search(r"20\.0 ms\s+0\.50x", table) and re.search(r"10\.0 ms\s+0\.25x", table)
    assert "100.0" in table  # best FPS of squeezenet-v1 (INT8, 10 ms)
    assert "not installed" in table


@pytest.mark.slow
def test_bench_runs_a_preset_against_ssdlite() -> None:
    result = CliRunner().invoke(main_group, ["bench", "detect", "--presets", "squeezenet-v1",
                                             "--repeats", "1", "--no-int8"])
    assert result.exit_code == 0, result.output
    assert "squeezenet-v1" in result.output and "ssdlite" in result.output
    assert "machine:" in result.output
