"""Method names, their configs from plain dicts (TOML tables), and building an agent for a task."""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any

from hrgl_bench.agents.registry import REFERENCE_POLICIES, make_reference_policy
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore

HIERARCHICAL = ("hrl", "achmp", "hrgl")
LEARNED = (*HIERARCHICAL, "flat")
METHOD_BASES = (*LEARNED, *REFERENCE_POLICIES)


class ConfigError(ValueError):
    """A bad method or suite parameter; ``key`` is its dotted path."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"{key}: {message}")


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
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return _coerce(value, arg, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(key, f"value {value!r} matches none of {hint}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(key, f"must be one of {list(args)}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(key, f"expected a list, got {type(value).__name__} {value!r}")
        inner = args[0] if args else Any
        if len(args) == 2 and args[1] is Ellipsis or len(args) == 1:
            return tuple(_coerce(v, inner, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(key, f"expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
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


def method_config(base: str, params: dict[str, Any], seed: int, prefix: str = "method"):
    """The config object of a method: HierarchyConfig, DQNConfig (flat) or None (references)."""
    from hrgl_bench.agents.dqn.learner import DQNConfig
    from hrgl_bench.agents.hierarchy.agent import HierarchyConfig

    if base not in METHOD_BASES:
        raise ConfigError(prefix, f"unknown method '{base}' (valid: {', '.join(METHOD_BASES)})")
    if base in HIERARCHICAL:
        default = HierarchyConfig(method=base, seed=seed)
        return dataclass_from_dict(HierarchyConfig, {**params, "method": base, "seed": seed}, prefix, base=default)
    if base == "flat":
        return dataclass_from_dict(DQNConfig, {**params, "seed": seed}, prefix, base=DQNConfig(seed=seed))
    if params:
        raise ConfigError(f"{prefix}.{sorted(params)[0]}", f"the '{base}' reference takes no parameters")
    return None


def build_agent(base: str, config, task: TaskConfig, seed: int, core: GridCore | None = None,
                device: str = "cpu"):
    """An agent for ``task``: learned agents read their layout off the task's observation. ``device`` is a
    torch device for the learners' networks (``resolve_device`` turns ``auto`` into one)."""
    if base in REFERENCE_POLICIES:
        return make_reference_policy(base, seed=seed)
    from hrgl_bench.agents.dqn.networks import ObsSpec
    from hrgl_bench.agents.flat import FlatDQNAgent
    from hrgl_bench.agents.hierarchy.agent import HierarchicalAgent

    core = core or GridCore(task, 1, seed=seed)
    spec = ObsSpec.from_space(core.observation_shape.space())
    if base == "flat":
        return FlatDQNAgent(spec, core.num_actions, config, device)
    return HierarchicalAgent(core.map, spec, core.actions, task.global_pool, config, device)
