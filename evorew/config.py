"""Generic loading of frozen dataclass configs from TOML/YAML files and ``key=value`` overrides.

A config is a (frozen) dataclass whose fields are plain values (bool, int, float, str), tuples of
them, ``X | None``, ``Literal[...]`` or nested config dataclasses. The file and the command line
are merged into a nested dict first, then :func:`from_dict` builds the dataclass, checking every
key and type and naming the offending key (with a did-you-mean suggestion) on error. Nothing here
mutates a config; :func:`to_dict` / :func:`from_dict` round-trip exactly.

Example::

    cfg = load_config(SearchConfig, "grid.toml", ["ppo.lr=1e-3", "budget.max_trainings=10"])
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A config file, key or value is invalid; the message names the key and what to do."""


def to_dict(cfg: Any) -> dict[str, Any]:
    """Nested plain dict of a config dataclass (tuples become lists), JSON/TOML serialisable."""
    if not dataclasses.is_dataclass(cfg) or isinstance(cfg, type):
        raise ConfigError(f"to_dict needs a dataclass instance, got {type(cfg).__name__}")
    return {f.name: _plain(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}


def _plain(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return to_dict(v)
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    return v


def from_dict(cls: type[T], d: Mapping[str, Any], _where: str = "") -> T:
    """Build config class ``cls`` from a nested dict; missing keys keep their defaults (for a
    nested section, the defaults of the field's default instance).

    A key the class retired (its ``RETIRED_KEYS``: key -> (value that meant today's behaviour,
    reason)) is dropped if it holds that value, and refused with the reason otherwise.

    Raises :class:`ConfigError` for unknown keys (listing the valid ones, with a did-you-mean)
    and for values of the wrong type; errors raised by the class's own validation are re-raised
    as :class:`ConfigError` naming the section.
    """
    if not dataclasses.is_dataclass(cls):
        raise ConfigError(f"{cls!r} is not a dataclass")
    if not isinstance(d, Mapping):
        raise ConfigError(f"section {_where or cls.__name__!r} must be a table, got {d!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    retired: Mapping[str, tuple[Any, str]] = getattr(cls, "RETIRED_KEYS", {})
    kwargs: dict[str, Any] = {}
    for key, value in d.items():
        where = f"{_where}{key}"
        if key not in fields and key in retired:
            kept, reason = retired[key]
            if value == kept:
                continue  # an old record of today's behaviour
            raise ConfigError(f"config key {where!r} = {value!r} is no longer valid: {reason}")
        if key not in fields:
            raise ConfigError(_unknown_key(where, key, fields, cls))
        default = fields[key].default
        if isinstance(value, Mapping) and dataclasses.is_dataclass(default):
            # a partial section overrides the field's own default instance (e.g. a preset),
            # not the nested class's defaults
            value = {**to_dict(default), **value}
        kwargs[key] = _convert(hints[key], value, where)
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as e:
        raise ConfigError(f"invalid {cls.__name__} in section {_where or '<top>'!r}: {e}") from e


def _unknown_key(where: str, key: str, fields: Mapping[str, Any], cls: type) -> str:
    close = difflib.get_close_matches(key, list(fields), n=1)
    hint = f" Did you mean {where[: -len(key)]}{close[0]!r}?" if close else ""
    return (
        f"unknown config key {where!r} for {cls.__name__}.{hint} "
        f"Valid keys: {', '.join(sorted(fields))}"
    )


def _convert(tp: Any, value: Any, where: str) -> Any:
    """Check/convert ``value`` against type hint ``tp`` (recursively)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in (a for a in args if a is not type(None)):
            try:
                return _convert(a, value, where)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(
            errors[0]
            if len(errors) == 1
            else f"{where}: {value!r} fits none of {[getattr(a, '__name__', str(a)) for a in args]}"
        )
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{where} must be one of {list(args)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        if dataclasses.is_dataclass(value) and isinstance(value, tp):
            return value
        return from_dict(tp, value, f"{where}.")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if args and len(args) != len(value):
            raise ConfigError(f"{where} must have {len(args)} entries, got {len(value)}")
        return tuple(
            _convert(a, v, f"{where}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if origin in (dict, Mapping) or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a table, got {value!r}")
        return dict(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    raise ConfigError(f"{where}: unsupported config type {tp!r}")


def parse_value(text: str) -> Any:
    """A command-line value as a TOML literal (``3``, ``1e-3``, ``true``, ``[1, 2]``, ``"a"``),
    falling back to the raw string (so ``executor=ray`` works unquoted)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(d: Mapping[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """A copy of nested dict ``d`` with each ``a.b.c=value`` override set (``d`` is untouched)."""
    out = json.loads(json.dumps(d))  # deep copy of plain data
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"override {item!r} is not of the form key.sub=value")
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            child = node.setdefault(p, {})
            if not isinstance(child, dict):
                raise ConfigError(f"override {item!r}: {p!r} is a value, not a section")
            node = child
        node[parts[-1]] = parse_value(text.strip())
    return out


def read_file(path: str | Path) -> dict[str, Any]:
    """The nested dict in a ``.toml``, ``.yaml``/``.yml`` or ``.json`` config file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    text = path.read_text()
    suffix = path.suffix.lower()
    try:
        if suffix == ".toml":
            data = tomllib.loads(text)
        elif suffix in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text) or {}
        elif suffix == ".json":
            data = json.loads(text)
        else:
            raise ConfigError(f"config file {path}: use a .toml, .yaml/.yml or .json file")
    except ConfigError:
        raise
    except Exception as e:  # parser errors of three libraries
        raise ConfigError(f"config file {path} could not be parsed: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a table at the top level")
    return data


def load_config(cls: type[T], path: str | Path | None = None, overrides: Iterable[str] = ()) -> T:
    """Defaults of ``cls``, updated by the file at ``path`` (if any), then by ``overrides``."""
    data = read_file(path) if path is not None else {}
    return from_dict(cls, apply_overrides(data, overrides))
