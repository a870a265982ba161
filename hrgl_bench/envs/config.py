"""Task parameters and their defaults: the single source of truth for grid and MuJoCo variants.

Defaults follow the paper where it speaks and uavSim (Theile et al., IROS 2020) where it is silent.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from enum import IntEnum

# The line-of-sight rules of hrgl_bench.envs.visibility (named here so this module imports nothing heavy).
LINE_OF_SIGHT_RULES = ("segment", "uavsim")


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


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines the coverage task and its observation, shared by both variants."""

    map: str = "urban"
    """A shipped map name, a path to a ``.txt`` map or a uavSim ``.png`` map, or a ``generated:HxW:seed=S``
    spec."""
    target_map: str | None = None
    """A uavSim target PNG for a ``.png`` map; None uses ``<map stem>_target.png`` beside the map if it exists
    (otherwise the map has no targets of its own and needs ``random_targets``)."""
    battery_range: tuple[int, int] = (50, 150)
    """Battery budget in actions, drawn uniformly (inclusive) per episode; every action costs 1."""
    sensor_half_size: int = 2
    """Half-size r of the square camera footprint: (2r+1)^2 cells."""
    local_size: int = 17
    """Side l of the egocentric local maps (odd)."""
    global_pool: int = 3
    """Block side g of the average-pooled global maps."""
    allow_hover: bool = True
    """With False the action set is N, E, S, W, LAND."""
    line_of_sight: str = "segment"
    """``"segment"`` (a cell is seen when the segment between cell centres crosses no obstacle's interior) or
    ``"uavsim"`` (uavSim's shadowing rays); see :mod:`hrgl_bench.envs.visibility`."""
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

    def __post_init__(self) -> None:
        lo, hi = self.battery_range
        _require(1 <= lo <= hi, f"battery_range must satisfy 1 <= low <= high, got {self.battery_range}")
        _require(self.sensor_half_size >= 0, f"sensor_half_size must be >= 0, got {self.sensor_half_size}")
        _require(self.local_size >= 1 and self.local_size % 2 == 1,
                 f"local_size must be a positive odd number, got {self.local_size}")
        _require(self.global_pool >= 1, f"global_pool must be >= 1, got {self.global_pool}")
        flo, fhi = self.target_fraction
        _require(0.0 < flo <= fhi <= 1.0, f"target_fraction must satisfy 0 < low <= high <= 1, got "
                 f"{self.target_fraction}")
        _require(self.max_steps is None or self.max_steps >= 1, f"max_steps must be >= 1, got {self.max_steps}")
        _require(self.action_mask in ("none", "refused", "return"),
                 f"action_mask must be 'none', 'refused' or 'return', got {self.action_mask!r}")
        _require(all(0.0 < m <= 1.0 for m in self.milestones),
                 f"milestones must lie in (0, 1], got {self.milestones}")
        _require(self.line_of_sight in LINE_OF_SIGHT_RULES,
                 f"line_of_sight must be one of {', '.join(LINE_OF_SIGHT_RULES)}, got {self.line_of_sight!r}")
        if self.start_cell is not None:
            start = self.start_cell
            _require(isinstance(start, tuple | list) and len(start) == 2
                     and all(isinstance(v, int) and not isinstance(v, bool) for v in start),
                     f"start_cell must be a (row, col) pair of integers, got {start!r}")
            object.__setattr__(self, "start_cell", (int(start[0]), int(start[1])))

    @property
    def actions(self) -> tuple[Action, ...]:
        if self.allow_hover:
            return tuple(Action)
        return (Action.NORTH, Action.EAST, Action.SOUTH, Action.WEST, Action.LAND)

    @property
    def num_actions(self) -> int:
        return len(self.actions)

    def with_overrides(self, **overrides) -> TaskConfig:
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise TypeError(f"unknown task parameter(s) {unknown}; valid: {sorted(known)}")
        return replace(self, **overrides)


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


# Per-map defaults for the registered environments; suites may override any of them. g follows the
# paper (3 on small maps, 5 on 50x50); battery ranges leave room for the paper's milestone step counts.
MAP_PRESETS: dict[str, dict] = {
    "urban": {"global_pool": 3, "battery_range": (50, 100)},
    "industrial": {"global_pool": 4, "battery_range": (80, 140)},
    "mahan": {"global_pool": 5, "battery_range": (250, 350)},
    "metropolis": {"global_pool": 8, "battery_range": (350, 450)},
}


def task_config_for_map(name: str, **overrides) -> TaskConfig:
    """The registered default task on a map, with ``overrides`` applied. Shipped maps get their presets; any
    other map (a path keeps its case) gets the plain :class:`TaskConfig` defaults."""
    key = str(name).lower()
    if key in MAP_PRESETS:
        return TaskConfig(map=key, **MAP_PRESETS[key]).with_overrides(**overrides)
    return TaskConfig(map=str(name)).with_overrides(**overrides)
