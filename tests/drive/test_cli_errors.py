"""Ordinary mistakes on the ``drive`` commands: one line, exit code 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from roadsight.cli.main import main


@pytest.fixture(scope="module")
def log(tmp_path_factory, write_bar_log) -> Path:
    return write_bar_log(tmp_path_factory.mktemp("log"), 30)


def _refused(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.parametrize(("override", "said"), [
    ("sequences.sequences=0", "sequences.sequences: 0 is out of range"),
    ("sequences.frame_size=[0,0]", "sequences.frame_size: [0, 0]"),
    ("optim.lr=-1", "optim.lr: -1.0 is out of range"),
])
def test_train_refuses_counts_sizes_and_rates_out_of_range(log, tmp_path, capsys, override,
                                                           said) -> None:
    err = _refused(["drive", "train", "--data", str(log), "--steps", "1", "--out",
                    str(tmp_path / "run"), "--quiet", "--set", override], capsys)
    assert said in err and not (tmp_path / "run").exists()


def test_compare_refuses_an_unknown_row_before_training(log, tmp_path, capsys) -> None:
    err = _refused(["drive", "compare", "--data", str(log), "--steps", "1", "--out",
                    str(tmp_path / "cmp"), "--rows", "L2 Fb Skip GT,L3"], capsys)
    assert "--rows: unknown L3" in err and "Base CNN" in err and "PilotNet" in err
    assert not (tmp_path / "cmp").exists()


def test_predict_refuses_a_video_name_it_cannot_write(log, tmp_path, capsys) -> None:
    from roadsight.core.checkpoint import save_checkpoint
    from roadsight.core.config import config_to_dict
    from roadsight.drive.config import DriveConfig
    from roadsight.drive.models import build_model

    config = DriveConfig()
    model = tmp_path / "m.pt"
    save_checkpoint(model, task="drive", config=config_to_dict(config),
                    model=build_model(config.model))
    err = _refused(["drive", "predict", "--model", str(model), "--data", str(log), "--out",
                    str(tmp_path / "x.avi")], capsys)
    assert "name a .mp4 or .gif file" in err and not (tmp_path / "x.avi").exists()


@pytest.mark.parametrize(("extra", "said"), [
    (["--video", "VIDEO.mp4"], "name a .gif file"),
    (["--limit", "50", "--max-steps", "10"], "--max-steps 10 is below --limit 50"),
], ids=["video-suffix", "max-steps-below-limit"])
def test_carracing_eval_checks_its_options_before_driving(tmp_path, capsys, extra,
                                                          said) -> None:
    video = tmp_path / "VIDEO.mp4"
    err = _refused(["drive", "carracing", "eval", "--expert", "--seeds", "0",
                    *[str(video) if a == "VIDEO.mp4" else a for a in extra]], capsys)
    assert said in err and not video.exists()


def test_train_default_run_folder_is_the_one_its_help_names(log, tmp_path, monkeypatch) -> None:
    from click.testing import CliRunner

    from roadsight.cli.main import main_group

    text = " ".join(CliRunner().invoke(main_group, ["drive", "train", "--help"]).output.split())
    assert "runs/drive/l2fbskip-gt" in text
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        main(["drive", "train", "--data", str(log), "--arch", "l2-fb-skip-gt", "--steps", "1",
              "--quiet", "--set", "sequences.frames=4", "--set", "model.hidden=4"])
    assert stop.value.code == 0
    assert (tmp_path / "runs" / "drive" / "l2fbskip-gt" / "checkpoints" / "last.pt").is_file()
