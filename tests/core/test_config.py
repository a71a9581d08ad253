from __future__ import annotations

import dataclasses

import pytest

from roadsight.core.config import (
    apply_overrides,
    config_from_dict,
    config_to_dict,
    load_config,
    parse_override,
    save_config,
)
from roadsight.core.errors import ConfigError


@dataclasses.dataclass
class Optim:
    lr: float = 0.01
    momentum: float = 0.9


@dataclasses.dataclass
class Model:
    name: str = "squeezenet-v1"
    taps: list[str] = dataclasses.field(default_factory=lambda: ["fire9"])
    input_size: tuple[int, int] = (384, 1248)
    weights: str | None = None
    optim: Optim = dataclasses.field(default_factory=Optim)


def test_nested_dict_builds_nested_dataclasses():
    cfg = config_from_dict(Model, {"optim": {"lr": 0.1}, "taps": ["fire9", "fire11"]})
    assert cfg.optim == Optim(lr=0.1)
    assert cfg.taps == ["fire9", "fire11"]


def test_unknown_key_is_an_error_naming_the_key():
    with pytest.raises(ConfigError, match=r"optim: unknown key.*lrr"):
        config_from_dict(Model, {"optim": {"lrr": 0.1}})


def test_wrong_type_is_an_error_naming_the_key():
    with pytest.raises(ConfigError, match=r"optim\.lr: expected a number"):
        config_from_dict(Model, {"optim": {"lr": "fast"}})
    with pytest.raises(ConfigError, match="input_size: expected 2 items"):
        config_from_dict(Model, {"input_size": [1, 2, 3]})


def test_int_is_accepted_for_float_but_bool_is_not():
    assert config_from_dict(Optim, {"lr": 1}).lr == 1.0
    with pytest.raises(ConfigError):
        config_from_dict(Optim, {"lr": True})


def test_yaml_round_trip_is_exact(tmp_path):
    cfg = Model(name="vgg16", taps=["conv5_3", "conv4_3"], weights="imagenet",
                optim=Optim(lr=0.005))
    path = tmp_path / "cfg.yaml"
    save_config(cfg, path)
    assert load_config(Model, path) == cfg
    assert config_to_dict(load_config(Model, path)) == config_to_dict(cfg)


def test_yaml_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nbogus: 3\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: unknown key\(s\) bogus"):
        load_config(Model, path)
    path.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml:\d+: not valid YAML"):
        load_config(Model, path)


def test_overrides_parse_values_and_refuse_unknown_keys():
    cfg = apply_overrides(Model(), ["optim.lr=0.5", "weights=null", "taps=[a, b]"])
    assert cfg.optim.lr == 0.5 and cfg.weights is None and cfg.taps == ["a", "b"]
    with pytest.raises(ConfigError, match="unknown key 'nope'"):
        apply_overrides(Model(), ["optim.nope=1"])
    with pytest.raises(ConfigError, match="expected key=value"):
        apply_overrides(Model(), ["optim.lr"])


@pytest.mark.parametrize(("text", "value"), [
    ("3e-4", 3e-4), ("1E5", 1e5), ("-2.5e-3", -2.5e-3), ("1.5e3", 1500.0), (".5e1", 5.0),
    ("+1e-2", 0.01), ("1.0e-05", 1e-5), ("0.0003", 0.0003), ("3", 3),
])
def test_scientific_notation_overrides_are_numbers(text, value):
    # PyYAML (YAML 1.1) reads "3e-4" as a string; --set optim.lr=3e-4 must still be a number.
    assert parse_override(f"optim.lr={text}") == ("optim.lr", value)
    assert apply_overrides(Model(), [f"optim.lr={text}"]).optim.lr == value


def test_words_that_look_numeric_stay_strings():
    assert parse_override("name=e5") == ("name", "e5")
    assert parse_override("name=3e") == ("name", "3e")
    assert parse_override("name=1e-4x") == ("name", "1e-4x")
    with pytest.raises(ConfigError, match="expected a number"):
        apply_overrides(Model(), ["optim.lr=fast"])


def test_a_yaml_preset_with_scientific_notation_loads(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("optim:\n  lr: 3e-4\n  momentum: 9E-1\n")
    assert load_config(Model, path).optim == Optim(lr=3e-4, momentum=0.9)
