"""The one rule of ``--resume``: only loop lengths, cadences, device and caches may change."""

from __future__ import annotations

import pytest
import torch

from roadsight.core.checkpoint import save_checkpoint
from roadsight.core.errors import ConfigError
from roadsight.core.resume import RESUME_HELP, SAFE_ON_RESUME, check_resume

SAVED = {"model": {"input_size": [96, 48], "classes": ["Car"]}, "optim": {"lr": 0.01},
         "loop": {"steps": 2, "log_every": 1, "checkpoint_every": 100, "eval_every": 0,
                  "amp": False}, "device": "cpu", "data": {"cache_mb": 64, "root": "a"}}


@pytest.fixture
def run(tmp_path):
    save_checkpoint(tmp_path / "checkpoints" / "last.pt", task="detect", config=SAVED,
                    model=torch.nn.Linear(1, 1))
    return tmp_path


def _with(**changes):
    config = {k: dict(v) if isinstance(v, dict) else v for k, v in SAVED.items()}
    for key, value in changes.items():
        section, _, name = key.partition("__")
        if name:
            config[section][name] = value
        else:
            config[section] = value
    return config


def test_steps_cadence_device_and_cache_may_change_on_resume(run) -> None:
    check_resume(run, _with(loop__steps=50, loop__log_every=5, loop__checkpoint_every=10,
                            loop__eval_every=20, device="cuda", data__cache_mb=1))


@pytest.mark.parametrize(("changes", "refused"), [
    ({"model__input_size": [128, 64]}, "model.input_size: [96, 48] -> [128, 64]"),
    ({"optim__lr": 0.1}, "optim.lr: 0.01 -> 0.1"),
    ({"data__root": "b"}, "data.root: 'a' -> 'b'"),
    ({"loop__amp": True}, "loop.amp: False -> True"),
])
def test_changes_to_model_data_or_optimisation_are_refused(run, changes, refused) -> None:
    with pytest.raises(ConfigError) as stop:
        check_resume(run, _with(loop__steps=9, **changes))
    message = str(stop.value)
    assert refused in message and "loop.steps:" not in message.split("only")[0]
    assert "\n" not in message


def test_several_refused_keys_are_all_listed_and_a_new_key_counts(run) -> None:
    config = _with(model__input_size=[1, 1], optim__lr=1.0)
    config["model"]["anchors"] = [[1, 2]]
    with pytest.raises(ConfigError, match=r"model.input_size.*model.anchors: None -> "
                                          r"\[\[1, 2\]\].*optim.lr"):
        check_resume(run, config)


def test_the_help_names_every_safe_key() -> None:
    assert all(key in RESUME_HELP for key in SAFE_ON_RESUME)


def test_nothing_to_resume_is_left_to_the_trainer(tmp_path) -> None:
    check_resume(tmp_path, _with(model__input_size=[1, 1]))
