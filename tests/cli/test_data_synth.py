"""``roadsight data synth ...``, ``data preview`` and ``bench synth`` from the command line."""

from __future__ import annotations

import pytest
from click.testing import CliRunner
from PIL import Image

from roadsight.cli.main import main, main_group


def _run(args: list[str]) -> str:
    result = CliRunner().invoke(main_group, args, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


def test_object_then_preview(tmp_path):
    out = tmp_path / "obj"
    _run(["data", "synth", "object", "--out", str(out), "--frames", "2", "--seed", "1",
          "--width", "414", "--height", "125"])
    assert len(list((out / "training" / "image_2").glob("*.png"))) == 2
    assert (out / "ImageSets" / "train.txt").exists() and (out / "ImageSets" / "val.txt").exists()
    _run(["data", "preview", str(out), "--out", str(tmp_path / "sheet.png"), "--frames", "2"])
    with Image.open(tmp_path / "sheet.png") as sheet:
        assert sheet.width > 600


def test_tracking_and_steering_then_preview(tmp_path):
    trk = tmp_path / "trk"
    _run(["data", "synth", "tracking", "--out", str(trk), "--sequences", "1", "--frames", "3",
          "--width", "414", "--height", "125"])
    assert (trk / "training" / "label_02" / "0000.txt").exists()
    assert (trk / "training" / "evaluate_tracking.seqmap.val").exists()
    _run(["data", "preview", str(trk), "--out", str(tmp_path / "t.png"), "--frames", "2"])
    steer = tmp_path / "steer"
    _run(["data", "synth", "steering", "--out", str(steer), "--frames", "3"])
    assert len((steer / "driving_log.csv").read_text().splitlines()) == 3
    _run(["data", "preview", str(steer), "--out", str(tmp_path / "s.png"), "--frames", "3"])
    assert (tmp_path / "s.png").exists()


def test_bad_input_exits_2(tmp_path):
    with pytest.raises(SystemExit) as stop:
        main(["data", "synth", "object", "--out", str(tmp_path), "--frames", "0"])
    assert stop.value.code == 2
    with pytest.raises(SystemExit) as stop:
        main(["data", "preview", str(tmp_path), "--out", str(tmp_path / "x.png")])
    assert stop.value.code == 2


def test_bench_synth_prints_frames_per_second():
    output = _run(["bench", "synth", "--frames", "1"])
    assert "frames/s" in output
