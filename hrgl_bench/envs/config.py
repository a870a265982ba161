"""Task parameters and their defaults: the single source of truth for grid and MuJoCo variants.

Defaults follow the paper where it speaks and uavSim (Theile et al., IROS 2020) where it is silent.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields, replace
from enum import IntEnum
from typing import Any

import numpy as np

from hrgl_bench.maps.gridmap import DEFAULT_LINE_OF_SIGHT, DEFAULT_SENSOR_HALF_SIZE, LINE_OF_SIGHT_RULES

# Per-map defaults for the registered environments, from each shipped map's header; suites may override them.
from hrgl_bench.maps.shipped import MAP_PRESETS


class Action(IntEnum):
    """Primitive actions. North is row - 1 (up in the text map and in renders)."""

    NORTH = 0
    EAST = 1
    SOUTH = 2
    WEST = 3
    HOVER = 4
    LAND = 5


# (drow, dcol) of each movement action.
MOVES: dict[Action, tuple[int, int]] = {
    Action.NORTH: (-1, 0),
    Action.EAST: (0, 1),
    Action.SOUTH: (1, 0),
    Action.WEST: (0, -1),
    Action.HOVER: (0, 0),
    Action.LAND: (0, 0),
}


class TaskConfigError(ValueError):
    """A task parameter of the wrong type or out of range; the message starts with the field's name."""

    def __init__(self, field_name: str, message: str):
        self.field = field_name
        super().__init__(f"{field_name} {message}")


def _describe(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def _int(name: str, value: Any, minimum: int) -> int:
    """An integer (Python or numpy, never bool or float) >= minimum, as a Python int."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise TaskConfigError(name, f"must be an integer >= {minimum}, got {_describe(value)}")
    if value < minimum:
        raise TaskConfigError(name, f"must be >= {minimum}, got {value}")
    return int(value)


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise TaskConfigError(name, f"must be a finite number, got {_describe(value)}")
    return float(value)


def _flag(name: str, value: Any) -> bool:
    # "no" and 0 are truthy or ambiguous; only real booleans say what they mean.
    if not isinstance(value, bool | np.bool_):
        raise TaskConfigError(name, f"must be True or False, got {_describe(value)}")
    return bool(value)


def _sequence(name: str, value: Any, length: int | None) -> tuple:
    if isinstance(value, str | bytes) or not isinstance(value, tuple | list | np.ndarray):
        raise TaskConfigError(name, f"must be a tuple, got {_describe(value)}")
    items = tuple(value)
    if length is not None and len(items) != length:
        raise TaskConfigError(name, f"must hold {length} values, got {len(items)}: {items!r}")
    return items


def _set(config: Any, name: str, value: Any) -> None:
    object.__setattr__(config, name, value)  # frozen dataclass: normalise lists and numpy scalars once


@dataclass(frozen=True)
class RewardConfig:
    """uavSim's published reward constants."""

    coverage: float = 0.4
    """Per newly covered target cell."""
    step: float = -0.2
    """Per step that does not end landed."""
    blocked: float = -1.0
    """Per move refused by the safety controller (obstacle, NFZ, map edge) or landing off a landing zone."""
    crash: float = -150.0
    """When the battery runs out while not landed."""

    def __post_init__(self) -> None:
        for f in fields(self):
            _set(self, f.name, _real(f"reward.{f.name}", getattr(self, f.name)))


# Above these a task is not a mistake numpy can survive but one that runs for minutes or exhausts memory.
MAX_BATTERY = 10**6
MAX_LOCAL_SIZE = 255


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines the coverage task and its observation, shared by both variants.

    Every field is checked for its type and range on construction (:class:`TaskConfigError` names the field);
    lists become tuples. Bounds that depend on the map (the sensor and the pooling block against the map's
    size) are checked when a core loads the map (:func:`hrgl_bench.envs.sizing.check_sizes_fit_map`)."""

    map: str = "urban"
    """A shipped map name, a path to a ``.txt`` map or a uavSim ``.png`` map, or a ``generated:HxW:seed=S``
    spec."""
    target_map: str | None = None
    """A uavSim target PNG for a ``.png`` map; None uses ``<map stem>_target.png`` beside the map if it exists
    (otherwise the map has no targets of its own and needs ``random_targets``)."""
    battery_range: tuple[int, int] = (50, 150)
    """Battery budget in actions, drawn uniformly (inclusive) per episode; every action costs 1."""
    sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE
    """Half-size r of the square camera footprint: (2r+1)^2 cells."""
    local_size: int = 17
    """Side l of the egocentric local maps (odd)."""
    global_pool: int = 3
    """Block side g of the average-pooled global maps."""
    allow_hover: bool = True
    """With False the action set is N, E, S, W, LAND."""
    line_of_sight: str = DEFAULT_LINE_OF_SIGHT
    """``"segment"`` (a cell is seen when the segment between cell centres crosses no obstacle's interior) or
    ``"uavsim"`` (uavSim's shadowing rays); see :mod:`hrgl_bench.maps.visibility`."""
    start_cell: tuple[int, int] | None = None
    """A fixed (row, col) start for every episode, e.g. to replay a uavSim scenario (with a fixed battery
    ``battery_range=(b, b)``); None draws a landing cell per episode."""
    random_targets: bool = False
    """Regenerate targets every episode with the seeded target generator instead of the map's own."""
    target_fraction: tuple[float, float] = (0.2, 0.5)
    """Share of the cells that can hold a target (free and seeable) that generated targets cover, when
    ``random_targets`` is set."""
    max_steps: int | None = None
    """Truncate episodes after this many steps; None means the battery alone ends them."""
    milestones: tuple[float, ...] = (0.55, 0.65)
    """Coverage rates whose first-arrival step is reported in ``info``."""
    action_mask: str = "refused"
    """Which actions ``info["action_mask"]`` / ``action_masks()`` allow (:mod:`hrgl_bench.envs.masks`):
    ``"none"``, ``"refused"`` (moves the safety controller would refuse are masked) or ``"return"`` (also
    every action after which no landing cell stays reachable on the budget left). Masks advise; they never
    change the dynamics. Agents and planners act within them."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The reward constants; a dict of :class:`RewardConfig` fields (a suite's ``reward = { crash = -100 }``)
    overrides them one by one."""

    def __post_init__(self) -> None:
        self._check_types()
        lo, hi = self.battery_range
        _require(1 <= lo <= hi <= MAX_BATTERY, "battery_range",
                 f"must satisfy 1 <= low <= high <= {MAX_BATTERY}, got {self.battery_range}")
        _require(self.local_size % 2 == 1, "local_size", f"must be a positive odd number, got {self.local_size}")
        _require(self.local_size <= MAX_LOCAL_SIZE, "local_size", f"must be <= {MAX_LOCAL_SIZE}, got {self.local_size}")
        flo, fhi = self.target_fraction
        _require(0.0 < flo <= fhi <= 1.0, "target_fraction", f"must satisfy 0 < low <= high <= 1, got "
                 f"{self.target_fraction}")
        _require(self.max_steps is None or self.max_steps <= MAX_BATTERY, "max_steps",
                 f"must be <= {MAX_BATTERY}, got {self.max_steps}")
        _require(self.action_mask in ("none", "refused", "return"), "action_mask",
                 f"must be 'none', 'refused' or 'return', got {self.action_mask!r}")
        _require(len(self.milestones) >= 1 and all(0.0 < m <= 1.0 for m in self.milestones), "milestones",
                 f"must be one or more rates in (0, 1], got {self.milestones}")
        _require(self.line_of_sight in LINE_OF_SIGHT_RULES, "line_of_sight",
                 f"must be one of {', '.join(LINE_OF_SIGHT_RULES)}, got {self.line_of_sight!r}")
        if self.start_cell is not None:
            start = _sequence("start_cell", self.start_cell, 2)
            _set(self, "start_cell", tuple(_int(f"start_cell[{i}]", v, 0) for i, v in enumerate(start)))

    def _check_types(self) -> None:
        if not isinstance(self.map, str) or not self.map.strip():
            raise TaskConfigError("map", f"must be a map name, path or generated: spec, got {_describe(self.map)}")
        if self.target_map is not None and (not isinstance(self.target_map, str) or not self.target_map.strip()):
            raise TaskConfigError("target_map", f"must be a path to a target PNG or None, got "
                                  f"{_describe(self.target_map)}")
        battery = _sequence("battery_range", self.battery_range, 2)
        _set(self, "battery_range", tuple(_int(f"battery_range[{i}]", v, 1) for i, v in enumerate(battery)))
        _set(self, "sensor_half_size", _int("sensor_half_size", self.sensor_half_size, 0))
        if isinstance(self.local_size, numbers.Integral) and not isinstance(self.local_size, bool) \
                and self.local_size < 1:
            raise TaskConfigError("local_size", f"must be a positive odd number, got {self.local_size}")
        _set(self, "local_size", _int("local_size", self.local_size, 1))
        _set(self, "global_pool", _int("global_pool", self.global_pool, 1))
        _set(self, "allow_hover", _flag("allow_hover", self.allow_hover))
        _set(self, "random_targets", _flag("random_targets", self.random_targets))
        fraction = _sequence("target_fraction", self.target_fraction, 2)
        _set(self, "target_fraction", tuple(_real(f"target_fraction[{i}]", v) for i, v in enumerate(fraction)))
        if self.max_steps is not None:
            _set(self, "max_steps", _int("max_steps", self.max_steps, 1))
        milestones = _sequence("milestones", self.milestones, None)
        _set(self, "milestones", tuple(_real(f"milestones[{i}]", v) for i, v in enumerate(milestones)))
        if isinstance(self.reward, dict):
            unknown = sorted(set(self.reward) - {f.name for f in fields(RewardConfig)}, key=str)
            if unknown:
                key = str(unknown[0])
                raise TaskConfigError(f"reward.{key}" if key.isidentifier() else f"reward[{key!r}]",
                                      "is not a reward constant (valid: "
                                      f"{', '.join(f.name for f in fields(RewardConfig))})")
            _set(self, "reward", RewardConfig(**self.reward))
        elif not isinstance(self.reward, RewardConfig):
            raise TaskConfigError("reward", f"must be a RewardConfig or a dict of its fields, got "
                                  f"{_describe(self.reward)}")


    @property
    def actions(self) -> tuple[Action, ...]:
        if self.allow_hover:
            return tuple(Action)
        return (Action.NORTH, Action.EAST, Action.SOUTH, Action.WEST, Action.LAND)

    @property
    def max_episode_steps(self) -> int:
        """The most steps an episode can last: ``max_steps``, else the largest battery (an action costs one unit).
        A milestone an episode never reaches counts as this many steps."""
        return self.max_steps or self.battery_range[1]

    @property
    def num_actions(self) -> int:
        return len(self.actions)

    def with_overrides(self, **overrides) -> TaskConfig:
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise TypeError(f"unknown task parameter(s) {unknown}; valid: {sorted(known)}")
        return replace(self, **overrides)


def _require(condition: bool, name: str, message: str) -> None:
    if not condition:
        raise TaskConfigError(name, message)


def task_config_for_map(name: str, **overrides) -> TaskConfig:
    """The registered default task on a map, with ``overrides`` applied. Shipped maps get their presets; any
    other map (a path keeps its case) gets the plain :class:`TaskConfig` defaults.

    Another shipped map than ``name`` is refused: it has a preset of its own, and running it with ``name``'s
    (pooling, battery) would silently mix the two. A map path or ``generated:`` spec runs with ``name``'s preset
    and the overrides given."""
    key = str(name).lower()
    other = overrides.get("map")
    if isinstance(other, str) and other.lower() in MAP_PRESETS and other.lower() != key:
        raise TaskConfigError("map", f"{other!r} conflicts with this id's map '{name}' (each shipped map has its "
                              f"own preset of pooling and battery); use {other.lower()}'s own id")
    if key in MAP_PRESETS:
        return TaskConfig(map=key, **MAP_PRESETS[key]).with_overrides(**overrides)
    return TaskConfig(map=str(name)).with_overrides(**overrides)


def grid_task_for_map(name: str, **overrides) -> TaskConfig:
    """The task of a registered grid id (``hrgl_bench/GridCoverage-<Map>-v0``) and of the grid envs' direct
    constructors: :func:`task_config_for_map`, with ``max_steps`` the largest battery where not given. On the grid
    every action costs one battery unit, so no episode outlasts its battery: the cap changes no episode, and makes
    the limit real where gymnasium reads one (``spec.max_episode_steps``, a ``TimeLimit``), as every suite sets it.
    (Not for the quadrotor, whose hovers cost less than a unit.)"""
    config = task_config_for_map(name, **overrides)
    return config if config.max_steps is not None else replace(config, max_steps=config.battery_range[1])
