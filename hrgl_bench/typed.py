"""Typed configs from plain values: the one coercion behind suite tables and configs built in Python.

:func:`dataclass_from_dict` builds a config dataclass from a dict (a TOML table), checking every key and
type; :func:`check_fields` runs the same checks over a config built in Python (call it from
``__post_init__``): ``batch_size=2.5``, ``hindsight="no"`` or ``hidden_sizes=[256.0]`` raise a
:class:`ConfigError` naming the field, and accepted values are normalised (lists to tuples, ints to floats
where a float is declared, numpy scalars to Python's).

This module imports nothing from the package, so every config module can use it.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from functools import cache
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A bad method or suite parameter; ``key`` is its dotted path."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"{key}: {message}")


@cache
def _field_types(cls) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def coerce_value(value: Any, hint: Any, key: str) -> Any:
    """``value`` checked against the type ``hint`` (and normalised); ConfigError naming ``key`` otherwise."""
    return _coerce(value, hint, key)


def _coerce(value: Any, hint: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ConfigError(key, f"expected a table of {hint.__name__} fields, got {type(value).__name__}")
        return dataclass_from_dict(hint, value, key)
    if origin in (typing.Union, types.UnionType):
        return _coerce_union(value, hint, args, key)
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(key, f"must be one of {list(args)}, got {value!r}")
        return value
    if origin is tuple:
        return _coerce_tuple(value, args, key)
    return _coerce_scalar(value, hint, key)


def _coerce_union(value: Any, hint: Any, args: tuple[Any, ...], key: str) -> Any:
    if value is None and type(None) in args:
        return None
    for arg in (a for a in args if a is not type(None)):
        try:
            return _coerce(value, arg, key)
        except ConfigError:
            continue
    raise ConfigError(key, f"value {value!r} matches none of {hint}")


def _coerce_tuple(value: Any, args: tuple[Any, ...], key: str) -> tuple:
    if not isinstance(value, list | tuple):
        raise ConfigError(key, f"expected a list, got {type(value).__name__} {value!r}")
    inner = args[0] if args else Any
    if len(args) == 2 and args[1] is Ellipsis or len(args) == 1:
        return tuple(_coerce(v, inner, f"{key}[{i}]") for i, v in enumerate(value))
    if len(value) != len(args):
        raise ConfigError(key, f"expected {len(args)} values, got {len(value)}")
    return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))


def _coerce_scalar(value: Any, hint: Any, key: str) -> Any:
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(key, f"expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"expected a string, got {value!r}")
        return value
    return value


def dataclass_from_dict(cls, data: dict[str, Any], prefix: str = "", base=None):
    """Build ``cls`` from a dict, checking every key and type; unknown keys list the valid ones."""
    types_ = _field_types(cls)
    unknown = sorted(set(data) - set(types_))
    if unknown:
        where = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise ConfigError(where, f"unknown key (valid keys: {', '.join(sorted(types_))})")
    values = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        hint = types_[name]
        if dataclasses.is_dataclass(hint) and base is not None and isinstance(value, dict):
            values[name] = dataclass_from_dict(hint, value, key, base=getattr(base, name))
        else:
            values[name] = _coerce(value, hint, key)
    try:
        return dataclasses.replace(base, **values) if base is not None else cls(**values)
    except (ValueError, TypeError) as exc:
        raise ConfigError(prefix or cls.__name__, str(exc)) from None


def check_fields(config) -> None:
    """Check and normalise every field of the frozen dataclass ``config`` in place (call from __post_init__)."""
    for name, hint in _field_types(type(config)).items():
        value = getattr(config, name)
        if dataclasses.is_dataclass(hint) and isinstance(value, hint):
            continue  # a nested config checked itself when it was built
        if isinstance(value, np.generic):
            value = value.item()
        object.__setattr__(config, name, coerce_value(value, hint, name))


def param_value(params: dict[str, Any], dotted: str) -> Any:
    """The value at a dotted path in nested params, or None."""
    node: Any = params
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node
