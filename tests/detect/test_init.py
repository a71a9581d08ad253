"""``--init``: a whole detector starts a new run; a checkpoint that does not fit is refused."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from roadsight.cli.main import main
from roadsight.core.checkpoint import save_checkpoint
from roadsight.core.config import apply_overrides, config_to_dict, save_config
from roadsight.core.errors import CheckpointError
from roadsight.detect.config import DetectConfig
from roadsight.detect.init import init_weights
from roadsight.detect.model import build_detector


def _checkpoint(path, model_config):
    torch.manual_seed(1)
    config = dataclasses.replace(DetectConfig(), model=model_config)
    model = build_detector(model_config)
    save_checkpoint(path, task="detect", config=config_to_dict(config), model=model)
    return model


def test_init_takes_weights_and_anchors(tiny_config, tmp_path) -> None:
    model = _checkpoint(tmp_path / "pre.pt", tiny_config())
    ours = dataclasses.replace(DetectConfig(), model=tiny_config(anchors="null"))
    config, state = init_weights(ours, tmp_path / "pre.pt")
    assert config.model.anchors == tiny_config().anchors  # k-means skipped: theirs taken
    for name, tensor in model.state_dict().items():
        assert torch.equal(state[name], tensor)


@pytest.mark.parametrize("change, needle", [
    ({"classes": "[Car,Pedestrian]"}, "classes ['Car'] in the checkpoint, ['Car', 'Pedestrian']"),
    ({"anchors": "[[10,10],[20,20],[30,30]]"}, "anchors [[15.0, 12.0]"),
    ({"input_size": "[128,64]"}, "input size [96, 48] in the checkpoint, [128, 64] here"),
    ({"backbone.taps": "[fire9]"}, "backbone taps ['fire5'] in the checkpoint, ['fire9']")])
def test_mismatch_is_refused_naming_it(tiny_config, tmp_path, change, needle) -> None:
    _checkpoint(tmp_path / "pre.pt", tiny_config())
    ours = dataclasses.replace(DetectConfig(), model=tiny_config(**change))
    with pytest.raises(CheckpointError, match="does not fit this config") as caught:
        init_weights(ours, tmp_path / "pre.pt")
    assert needle in str(caught.value)


def test_cli_refuses_mismatched_init_in_one_line(tiny_kitti, tiny_config, tmp_path,
                                                 capsys) -> None:
    _checkpoint(tmp_path / "pre.pt", tiny_config())
    preset = tmp_path / "two.yaml"
    config = apply_overrides(dataclasses.replace(DetectConfig(), model=tiny_config()),
                             ["model.classes=[Car,Cyclist]", "loop.steps=1"])
    save_config(config, preset)
    with pytest.raises(SystemExit) as stop:
        main(["detect", "train", "--config", str(preset), "--data", str(tiny_kitti),
              "--init", str(tmp_path / "pre.pt"), "--out", str(tmp_path / "run")])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "classes ['Car'] in the checkpoint, ['Car', 'Cyclist'] here" in err
    assert "Traceback" not in err
    assert not (tmp_path / "run" / "checkpoints").exists()
