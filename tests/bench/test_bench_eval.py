"""``roadsight bench eval`` on a small set: it runs end to end and reports what it promises."""

from __future__ import annotations

from click.testing import CliRunner

from roadsight.bench.eval_speed import DEVKIT_REFERENCE_S, measure_eval_speed
from roadsight.bench.eval_synthetic import write_eval_set
from roadsight.cli.main import main_group
from roadsight.metrics.kitti_object import evaluate_kitti_object


def test_synthetic_set_has_kitti_like_content(tmp_path):
    label_dir, result_dir, n_gt, n_det = write_eval_set(tmp_path, n_frames=60, seed=3)
    assert len(list(label_dir.glob("*.txt"))) == 60
    text = "".join(p.read_text() for p in label_dir.glob("*.txt"))
    assert "DontCare" in text and "Van" in text
    assert n_det > n_gt / 2
    result = evaluate_kitti_object(label_dir, result_dir)
    assert set(result.classes) == {"Car", "Pedestrian", "Cyclist"}
    assert 20 < result.classes["Car"]["moderate"].ap_r40 < 100


def test_measurement_reports_api_and_cli_against_the_devkit_reference(tmp_path):
    speed = measure_eval_speed(n_frames=40, repeats=1, work_dir=tmp_path)
    assert len(speed.api_s) == len(speed.cli_s) == 1
    text = speed.report()
    assert "reference figure" in text and f"{DEVKIT_REFERENCE_S:.1f} s" in text
    assert "API" in text and "CLI" in text and "ratio" in text


def test_bench_eval_command_prints_the_report():
    run = CliRunner().invoke(main_group, ["bench", "eval", "--frames", "30", "--repeats", "1"])
    assert run.exit_code == 0, run.output
    assert "C++ devkit: 0.4 s" in run.output
