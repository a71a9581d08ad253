"""Bad configs: every key of every task config, given a wrong type or a misspelt sibling, in a
YAML file or a CLI override, is a ConfigError that names the key (and the file).

The keys are discovered from the config dataclasses, so a field added tomorrow is covered.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from roadsight.core.config import apply_overrides, load_config
from roadsight.core.errors import ConfigError

TASK_CONFIGS = ["roadsight.detect.config:DetectConfig", "roadsight.video.config:VideoConfig",
                "roadsight.drive.config:DriveConfig", "roadsight.core.trainer:LoopConfig"]
# Values of every YAML kind; for each key the first one its annotation does not allow is used.
CANDIDATES: list[Any] = ["not-a-valid-value", 12.5, [1], {"k": 1}, True]


def _config_class(target: str) -> type:
    module, name = target.split(":")
    return getattr(importlib.import_module(module), name)


def _leaves(cls: type, prefix: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Any]]:
    """(key path, annotation) of every non-dataclass field, depth first."""
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        tp = hints[field.name]
        if dataclasses.is_dataclass(tp):
            yield from _leaves(tp, (*prefix, field.name))
        else:
            yield (*prefix, field.name), tp


def _nodes(cls: type, prefix: tuple[str, ...] = ()) -> Iterator[tuple[str, ...]]:
    """Key paths of the config itself and of every nested dataclass (where keys can be added)."""
    yield prefix
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[field.name]):
            yield from _nodes(hints[field.name], (*prefix, field.name))


def _allows(tp: Any, value: Any) -> bool:
    """Whether the annotation admits the value, by the plain reading of the annotation."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return True
    if origin in (typing.Union, types.UnionType):
        return any(option is not type(None) and _allows(option, value) for option in args)
    if origin is typing.Literal:
        return value in args
    if origin in (list, tuple):
        return isinstance(value, list)
    if origin is dict or dataclasses.is_dataclass(tp):
        return isinstance(value, dict)
    if tp is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, tp)


def _wrong_value(tp: Any) -> Any:
    return next(value for value in CANDIDATES if not _allows(tp, value))


def _nested(keys: tuple[str, ...], value: Any) -> dict[str, Any]:
    data: Any = value
    for key in reversed(keys):
        data = {key: data}
    return data


@pytest.fixture(params=TASK_CONFIGS, ids=lambda target: target.split(":")[1])
def config_class(request: pytest.FixtureRequest) -> type:
    return _config_class(request.param)


def test_every_key_with_a_wrong_type_in_a_file_names_the_file_and_the_key(
        config_class: type, tmp_path: Path) -> None:
    path = tmp_path / "run.yaml"
    leaves = list(_leaves(config_class))
    assert len(leaves) >= 6
    for keys, tp in leaves:
        value = _wrong_value(tp)
        path.write_text(yaml.safe_dump(_nested(keys, value)))
        with pytest.raises(ConfigError) as caught:
            load_config(config_class, path)
        message = str(caught.value)
        assert str(path) in message and ".".join(keys) in message, (keys, value, message)


def test_an_unknown_key_at_any_level_of_a_file_names_the_file_and_the_key(
        config_class: type, tmp_path: Path) -> None:
    path = tmp_path / "run.yaml"
    for keys in _nodes(config_class):
        path.write_text(yaml.safe_dump(_nested((*keys, "learning_rat"), 0.1)))
        with pytest.raises(ConfigError) as caught:
            load_config(config_class, path)
        message = str(caught.value)
        assert str(path) in message and "learning_rat" in message, (keys, message)


def test_every_key_with_a_wrong_type_as_an_override_names_the_key(config_class: type) -> None:
    base = config_class()
    for keys, tp in _leaves(config_class):
        override = f"{'.'.join(keys)}={json.dumps(_wrong_value(tp))}"
        with pytest.raises(ConfigError) as caught:
            apply_overrides(base, [override])
        assert ".".join(keys) in str(caught.value), (override, str(caught.value))


def test_unknown_or_malformed_overrides_name_the_override(config_class: type) -> None:
    base = config_class()
    first = next(iter(_leaves(config_class)))[0]
    for override in ["learning_rat=0.1", f"{'.'.join(first)}.deeper=1", "no_equals_sign",
                     "=3", f"{'.'.join(first)}=[unclosed"]:
        with pytest.raises(ConfigError) as caught:
            apply_overrides(base, [override])
        assert override in str(caught.value)


@pytest.mark.parametrize("content", [
    pytest.param(b"model: [unclosed\n", id="not YAML"),
    pytest.param(b"- a\n- b\n", id="a list, not a mapping"),
    pytest.param(b"just a sentence\n", id="a scalar, not a mapping"),
    pytest.param(b"model:\n  backbone: 3\n", id="a number where a section goes"),
])
def test_files_that_are_not_config_mappings_give_config_error(content: bytes,
                                                             tmp_path: Path) -> None:
    from roadsight.detect.config import DetectConfig

    path = tmp_path / "run.yaml"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as caught:
        load_config(DetectConfig, path)
    assert str(path) in str(caught.value)
    assert "\n" not in str(caught.value), "the CLI prints this as its one-line error"


@pytest.mark.parametrize("what", ["binary file", "folder"])
def test_unreadable_config_files_give_config_error(what: str, tmp_path: Path) -> None:
    from roadsight.core.trainer import LoopConfig

    path = tmp_path / "run.yaml"
    if what == "binary file":
        path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    else:
        path.mkdir()
    with pytest.raises(ConfigError) as caught:
        load_config(LoopConfig, path)
    assert str(path) in str(caught.value)
