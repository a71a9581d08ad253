"""``drive train --resume`` and ``drive carracing train --resume`` follow the shared rule."""

from __future__ import annotations

from pathlib import Path

import pytest

from roadsight.cli.main import main


def _train(*args: str) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["drive", "train", *args])
    assert stop.value.code == 0


def test_drive_resume_refuses_a_new_learning_rate_and_keeps_the_run(write_bar_log, tmp_path,
                                                                    capsys) -> None:
    log = write_bar_log(tmp_path / "log", 40)
    run = tmp_path / "run"
    common = ["--data", str(log), "--arch", "l1", "--out", str(run), "--quiet",
              "--set", "sequences.frames=4", "--set", "model.hidden=4"]
    _train(*common, "--steps", "2")
    saved = (run / "config.yaml").read_bytes()
    with pytest.raises(SystemExit) as stop:
        main(["drive", "train", *common, "--steps", "4", "--resume", "--set", "optim.lr=0.5",
              "--set", "loop.log_every=1"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "optim.lr: 0.001 -> 0.5" in err
    assert "loop.log_every:" not in err and (run / "config.yaml").read_bytes() == saved
    _train(*common, "--steps", "4", "--resume", "--set", "loop.log_every=1")
    assert "steps: 4" in (run / "config.yaml").read_text()


def test_carracing_train_resumes_from_its_saved_config(write_bar_log, tmp_path: Path,
                                                       capsys) -> None:
    log = write_bar_log(tmp_path / "log", 40)
    run = tmp_path / "run"
    args = ["drive", "carracing", "train", "--data", str(log), "--arch", "l1", "--out",
            str(run), "--quiet", "--set", "sequences.frames=4", "--set", "model.hidden=4",
            "--set", "sequences.frame_size=[40,80]", "--set", "test=0.2"]
    with pytest.raises(SystemExit) as stop:
        main([*args, "--steps", "2"])
    assert stop.value.code == 0
    with pytest.raises(SystemExit) as stop:
        main([*args, "--steps", "3", "--resume", "--set", "model.hidden=8"])
    assert stop.value.code == 2 and "model.hidden: 4 -> 8" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        main([*args, "--steps", "3", "--resume"])
    assert stop.value.code == 0
    assert (run / "checkpoints" / "last.pt").is_file()
