"""``--set`` / ``key=value`` overrides reach the config of every command that takes them with
the type the field declares, scientific notation included (``3e-4``, the example of
``drive train --help``, which PyYAML alone reads as a string).

Each test stops the command where it would start training (the training function is replaced
by one that records the config it was given), so it checks the command's own parsing path.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from roadsight.core.errors import RoadsightError

Cli = Callable[..., tuple[int, str, str]]  # the ``cli`` fixture of conftest.py


class _Reached(RoadsightError):
    """Raised by the stand-in training function: the command got that far."""


@pytest.fixture
def captured(monkeypatch: pytest.MonkeyPatch) -> Callable[[str, str], dict[str, Any]]:
    """Replace ``module.name`` by a function that records its arguments and stops."""

    def patch(module: str, name: str) -> dict[str, Any]:
        seen: dict[str, Any] = {}

        def stand_in(*args: Any, **kwargs: Any) -> None:
            seen["args"], seen["kwargs"] = args, kwargs
            raise _Reached("stopped before training")

        monkeypatch.setattr(f"{module}.{name}", stand_in)
        return seen

    return patch


def _stopped_before_training(code: int, err: str) -> None:
    assert code == 2 and "stopped before training" in err, err


def test_drive_train_set_takes_scientific_notation(captured, tmp_path: Path, cli: Cli) -> None:
    seen = captured("roadsight.drive.train", "train")
    code, _, err = cli(["drive", "train", "--out", str(tmp_path / "run"),
                        "--set", "optim.lr=3e-4", "--set", "optim.weight_decay=1E-5"])
    _stopped_before_training(code, err)
    config = seen["args"][0]
    assert config.optim.lr == 3e-4 and config.optim.weight_decay == 1e-5


def test_detect_train_override_takes_scientific_notation(captured, tmp_path: Path,
                                                         cli: Cli) -> None:
    seen = captured("roadsight.detect.train", "train")
    code, _, err = cli(["detect", "train", "--data", str(tmp_path), "--device", "cpu",
                        "--out", str(tmp_path / "run"), "optim.lr=3e-4",
                        "optim.weight_decay=5e-4"])
    _stopped_before_training(code, err)
    config = seen["args"][0]
    assert config.optim.lr == 3e-4 and config.optim.weight_decay == 5e-4


def test_video_train_override_takes_scientific_notation(captured, tmp_path: Path,
                                                        cli: Cli) -> None:
    seen = captured("roadsight.video.train", "train")
    code, _, err = cli(["video", "train", "--detector", str(tmp_path / "d.pt"),
                        "--data", str(tmp_path), "--device", "cpu",
                        "--out", str(tmp_path / "run"), "optim.lr=3e-4"])
    _stopped_before_training(code, err)
    assert seen["args"][0].optim.lr == 3e-4


def test_track_run_set_takes_scientific_notation_and_checks_types(
        captured, tmp_path: Path, cli: Cli) -> None:
    seen = captured("roadsight.track.runner", "track_folder")
    code, _, err = cli(["track", "run", "--det", str(tmp_path), "--out", str(tmp_path / "t"),
                        "--set", "high_score=5e-1", "--set", "low_score=1E-1"])
    _stopped_before_training(code, err)
    tracker = seen["args"][2]
    assert (tracker.config.high_score, tracker.config.low_score) == (0.5, 0.1)
    # A value of the wrong type is refused naming the parameter, before numpy sees it.
    code, _, err = cli(["track", "run", "--det", str(tmp_path), "--out", str(tmp_path / "t"),
                        "--tracker", "sort", "--set", "min_hits=two"])
    assert code == 2 and "sort.min_hits: expected an integer, got 'two'" in err, err
