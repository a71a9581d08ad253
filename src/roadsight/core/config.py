"""Config dataclasses <-> plain dicts <-> YAML, strictly.

Why strict: a misspelt key in a YAML preset silently falling back to a default is the classic
way to train the wrong model for a day. Unknown keys and wrong types are ``ConfigError``s that
name the key (and the file when there is one).
"""

from __future__ import annotations

import dataclasses
import functools
import re
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import ConfigError

T = TypeVar("T")
# Top-level keys of a run's config.yaml that record how it ran (core.trainer), not what.
RUN_FACTS = ("world_size",)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Check ``value`` against the annotation ``tp``; build nested dataclasses from dicts."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(tp)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _coerce(value, option, where)
            except ConfigError as problem:
                errors.append(str(problem))
        raise ConfigError(errors[0] if len(errors) == 1 else
                          f"{where}: {value!r} matches none of {_type_name(tp)}")
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"{where}: {value!r} is not one of {list(typing.get_args(tp))}")
        return value
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping for {tp.__name__}, got {value!r}")
        return config_from_dict(tp, value, where)
    if origin in (list, tuple):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} items, got {len(value)}")
            return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in
                         enumerate(zip(value, args, strict=True)))
        item = args[0] if args else Any
        items = [_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        key_tp, val_tp = typing.get_args(tp) or (Any, Any)
        return {_coerce(k, key_tp, where): _coerce(v, val_tp, f"{where}.{k}")
                for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp in (str, bool):
        if not isinstance(value, tp):
            raise ConfigError(f"{where}: expected {tp.__name__}, got {value!r}")
        return value
    if isinstance(tp, type) and not isinstance(value, tp):
        raise ConfigError(f"{where}: expected {tp.__name__}, got {value!r}")
    return value


def config_from_dict(cls: type[T], data: dict[str, Any], where: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; unknown keys and wrong types raise ConfigError."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where or cls.__name__}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where or cls.__name__}: unknown key(s) {', '.join(unknown)} "
                          f"(known: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, value in data.items():
        key_where = f"{where}.{name}" if where else name
        kwargs[name] = _coerce(value, hints[name], key_where)
    return cls(**kwargs)


def config_to_dict(obj: Any) -> Any:
    """Plain dict/list/scalar form of a (nested) config dataclass, ready for YAML or torch.save."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: config_to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list | tuple):
        return [config_to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: config_to_dict(v) for k, v in obj.items()}
    if isinstance(obj, Path):
        return str(obj)
    return obj


@functools.cache
def _yaml_loader() -> type:
    """PyYAML's safe loader, reading numbers as YAML 1.2 (and every other tool) does.

    PyYAML implements YAML 1.1, where a float needs a dot: ``3e-4`` and ``1e5`` come back as
    strings, so ``--set optim.lr=3e-4`` would be refused as "expected a number". The extra
    resolver reads exponent forms without a dot as floats; everything else is unchanged.
    """
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*|\.[0-9_]+|[0-9][0-9_]*\.[0-9_]*)[eE][-+]?[0-9]+$"),
        list("-+0123456789."))
    return Loader


def parse_yaml(text: str) -> Any:
    """``yaml.safe_load`` with YAML 1.2 numbers (see :func:`_yaml_loader`)."""
    import yaml

    return yaml.load(text, Loader=_yaml_loader())  # a SafeLoader subclass: no object tags


def parse_override(override: str) -> tuple[str, Any]:
    """``"key.sub=value"`` -> ``("key.sub", value)``, the value read as YAML (``3e-4`` a float).

    The one parser of every command's ``--set``; a malformed pair is a ConfigError.
    """
    import yaml

    key, sep, raw = override.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"override {override!r}: expected key=value")
    try:
        return key, parse_yaml(raw)
    except yaml.YAMLError:
        raise ConfigError(f"override {override!r}: value is not valid YAML") from None


def load_config(cls: type[T], path: str | Path) -> T:
    """Read a YAML file into dataclass ``cls``; errors name the file and the key."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except UnicodeDecodeError as problem:
        raise ConfigError(f"{path}: not a UTF-8 text file (byte {problem.start})") from None
    except OSError as problem:
        raise ConfigError(f"{path}: cannot read config ({problem.strerror or problem})") from None
    try:
        data = parse_yaml(text)
    except yaml.YAMLError as problem:
        # PyYAML's own message spans several lines with a caret drawing; keep one line.
        mark = getattr(problem, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        why = getattr(problem, "problem", None) or type(problem).__name__
        raise ConfigError(f"{path}{line}: not valid YAML ({why})") from None
    if isinstance(data, dict):
        # How a run was launched, written into its config.yaml by core.trainer; not a setting.
        data = {k: v for k, v in data.items() if k not in RUN_FACTS}
    return config_from_dict(cls, data or {}, where=str(path))


def dump_config(obj: Any) -> str:
    """YAML text of a config dataclass (keys in declaration order)."""
    import yaml

    return yaml.safe_dump(config_to_dict(obj), sort_keys=False)


def save_config(obj: Any, path: str | Path) -> None:
    """Write a config dataclass as YAML, atomically."""
    atomic_write_text(path, dump_config(obj))


def apply_overrides(obj: T, overrides: list[str] | tuple[str, ...]) -> T:
    """Return a copy of ``obj`` with ``key.sub=value`` overrides (see :func:`parse_override`)."""
    data = config_to_dict(obj)
    for override in overrides:
        key, value = parse_override(override)
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(f"override {override!r}: unknown key {part!r}")
            node = node[part]
        if not isinstance(node, dict) or parts[-1] not in node:
            raise ConfigError(f"override {override!r}: unknown key {parts[-1]!r}")
        node[parts[-1]] = value
    return config_from_dict(type(obj), data, where="overrides")
