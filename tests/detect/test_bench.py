"""``roadsight bench detect``: the table's ratios, a missing peer, and a run on a tiny preset."""

from __future__ import annotations

import re

import pytest
import torch
from click.testing import CliRunner
from torch import nn

from roadsight.cli.main import main_group
from roadsight.detect import bench
from roadsight.detect.bench import (
    EAGER,
    ORT_FP32,
    ORT_INT8,
    SSDLITE,
    YOLO,
    BenchRow,
    Latency,
    format_profile,
    format_rows,
    run_bench,
)


def test_ratios_are_to_yolo11n_onnxruntime_fp32_wall_latency() -> None:
    rows = [BenchRow(YOLO, ORT_FP32, 2.6, Latency(40.0, 70.0)),
            BenchRow("squeezenet-v1", ORT_FP32, 2.0, Latency(20.0, 35.0)),
            BenchRow("squeezenet-v1", ORT_INT8, 2.0, Latency(10.0, 18.0)),
            BenchRow(SSDLITE, ORT_FP32, 3.4, Latency(80.0, 150.0))]
    table = format_rows(rows)
    assert re.search(r"squeezenet-v1\s+onnxruntime int8\s+2\.00\s+10\.0\s+18\.0\s+100\.0"
                     r"\s+0\.25x", table)
    assert re.search(r"ssdlite320_mobilenet_v3_large\s+onnxruntime fp32.*2\.00x", table)
    assert "(40.0 ms); below 1 is faster" in table


def test_without_yolo11n_rows_say_not_installed_and_no_ratio_is_invented() -> None:
    rows = [BenchRow(YOLO, EAGER, 0.0, None, note="not installed (pip install -e .[bench])"),
            BenchRow(YOLO, ORT_FP32, 0.0, None, note="not installed (pip install -e .[bench])"),
            BenchRow("squeezenet-v1", ORT_FP32, 2.0, Latency(20.0, 35.0))]
    table = format_rows(rows)
    assert table.count("not installed") == 2
    assert "x" not in table.splitlines()[3].split()[-1]  # squeezenet-v1 has no ratio cell
    assert "ratio: not available" in table


class _TinyPeer(nn.Module):
    """Stands in for a peer network: the bench only needs a module taking B×3×H×W images."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(3, channels, 3, stride=8)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.conv(images)


@pytest.fixture
def tiny_preset(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text("model:\n  backbone: {name: squeezenet_v1, taps: [fire5], weights: null}\n"
                    "  classes: [Car]\n  anchors: [[15, 12], [25, 18], [35, 25]]\n")
    return str(path)


@pytest.mark.parametrize("yolo_installed", [True, False])
def test_bench_times_every_runtime_of_a_preset_next_to_the_peers(
        tiny_preset, monkeypatch, yolo_installed) -> None:
    import numpy as np

    monkeypatch.setattr(bench, "load_ssdlite", lambda: _TinyPeer(4))
    monkeypatch.setattr(bench, "INPUT_HW", (96, 256))  # the table's shape, not KITTI's size
    result = run_bench([tiny_preset], repeats=1, int8=True, peers=True,
                       calibration=[np.zeros((60, 200, 3), np.uint8)], progress=lambda _: None,
                       threads=1, profile=True,
                       yolo_loader=lambda _: _TinyPeer(8) if yolo_installed else None)
    assert [(r.network, r.runtime) for r in result.rows] == [
        (YOLO, EAGER), (YOLO, ORT_FP32), (SSDLITE, EAGER), (SSDLITE, ORT_FP32),
        (tiny_preset, EAGER), (tiny_preset, ORT_FP32), (tiny_preset, ORT_INT8)]
    assert all((r.latency is None) == (r.network == YOLO and not yolo_installed)
               for r in result.rows)
    table = format_rows(result.rows)
    assert len(table.splitlines()) == 1 + 7 + 1
    assert len(re.findall(r"\d\.\d\dx", table)) == (7 if yolo_installed else 0)
    assert result.profile and result.profiled.split(" / ")[1] in (ORT_FP32, ORT_INT8)
    assert "by operator type:" in format_profile(result)
    assert torch.get_num_threads() == 1  # restored (the fixture pins 1 thread)


def test_a_preset_with_k_means_anchors_is_timed_with_as_many_fixed_shapes(tmp_path) -> None:
    path = tmp_path / "kmeans.yaml"
    path.write_text("model:\n  backbone: {name: squeezenet_v1, taps: [fire5], weights: null}\n"
                    "  anchors: null\n  anchors_k: 5\n  input_size: [96, 48]\n")
    config = bench.bench_config(str(path))
    assert len(config.anchors) == 5 and config.input_size == [1248, 384]


def test_yolo11n_loader_reports_missing_ultralytics_as_none(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(bench.importlib.util, "find_spec", lambda name: None)
    assert bench.load_yolo11n(tmp_path) is None


@pytest.mark.slow
def test_bench_runs_a_preset_against_the_peers() -> None:
    result = CliRunner().invoke(main_group, ["bench", "detect", "--presets", "squeezenet-v1",
                                             "--repeats", "1", "--no-int8", "--no-profile"])
    assert result.exit_code == 0, result.output
    assert "squeezenet-v1" in result.output and "ssdlite" in result.output
    assert "machine:" in result.output
