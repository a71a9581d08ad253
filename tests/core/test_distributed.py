"""The single-process side of data parallelism: shards, speed settings, run facts, dropout."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from roadsight.core.config import load_config
from roadsight.core.distributed import WHOLE, Shard, global_count, globalise_dropout
from roadsight.core.errors import RoadsightError
from roadsight.core.trainer import LoopConfig, resolve_speed
from roadsight.detect.config import DetectConfig


def test_shards_split_the_global_batch_into_equal_consecutive_parts() -> None:
    assert WHOLE.positions(6) == range(0, 6)
    assert [Shard(r, 3).positions(6) for r in range(3)] == [range(0, 2), range(2, 4),
                                                              range(4, 6)]
    with pytest.raises(RoadsightError, match="batch size 5 is not a multiple of the 2"):
        Shard(1, 2).positions(5)


def test_speed_settings_are_off_on_cpu_unless_asked_for() -> None:
    speed = resolve_speed(LoopConfig(), "cpu")
    assert (speed.amp, speed.channels_last, speed.workers, speed.pin_memory) == \
        (False, False, 0, False)
    asked = resolve_speed(LoopConfig(amp=True, channels_last=True, workers=3), "cpu")
    assert (asked.amp, asked.amp_dtype, asked.scaler, asked.channels_last, asked.workers) == \
        (True, torch.bfloat16, False, True, 3)
    with pytest.raises(RoadsightError, match="workers must be 0"):
        resolve_speed(LoopConfig(workers=-1), "cpu")


def test_world_size_in_a_run_config_is_not_read_back_as_a_setting(tmp_path: Path) -> None:
    path = tmp_path / "config.yaml"
    path.write_text("seed: 3\nworld_size: 2\n")
    assert load_config(DetectConfig, path).seed == 3
    path.write_text("seed: 3\nmodel: {world_size: 2}\n")  # only the top-level run fact
    with pytest.raises(RoadsightError, match="world_size"):
        load_config(DetectConfig, path)


def test_global_dropout_alone_drops_like_dropout_and_keeps_the_state_dict() -> None:
    model = torch.nn.Sequential(torch.nn.Linear(4, 64), torch.nn.Dropout(0.5))
    keys = model.state_dict().keys()
    globalise_dropout(model)
    assert type(model[1]).__name__ == "GlobalDropout" and model.state_dict().keys() == keys
    x = torch.ones(8, 64)
    torch.manual_seed(0)
    y = model[1](x)
    assert set(y.unique().tolist()) == {0.0, 2.0}
    assert 0.3 < (y == 0).float().mean() < 0.7
    model.eval()
    assert torch.equal(model[1](x), x)


def test_global_count_alone_is_the_count() -> None:
    assert global_count(torch.tensor(7)).item() == 7.0
