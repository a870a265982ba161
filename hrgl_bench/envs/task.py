"""The coverage task's shared base: the batched episode state, its metrics and the first observation.

Both task cores derive from :class:`CoverageTask`: the grid's :class:`~hrgl_bench.envs.grid.core.GridCore`
(N envs stepped in numpy) and the MuJoCo variant's
:class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask` (one env flown). The base holds what the two
share: the map and its move tables, the action-mask rule, the coverage bookkeeping, the observation builder, the
episode draws and the per-env state arrays. The cores add only how an action moves the UAV and what it sees.

To add a per-episode metric, add one entry to :meth:`CoverageTask.read_metrics`: the batched
:meth:`~CoverageTask.metrics`, the per-env :meth:`~CoverageTask.metrics_of` and so every env's ``info`` derive
from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrgl_bench.envs.config import Action, TaskConfig, task_config_for_map
from hrgl_bench.envs.coverage import CoverageTracker
from hrgl_bench.envs.episodes import EpisodeStarts, SeedArg
from hrgl_bench.envs.masks import ActionMasker, home_distances, move_tables
from hrgl_bench.envs.observation import ObservationBuilder, layout_for
from hrgl_bench.envs.task_map import load_task_map, task_map_checks
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.validation import validate_map

# The step cap when ``TaskConfig.max_steps`` is None: far beyond any battery, and still an int32 step count.
NO_STEP_LIMIT = int(np.iinfo(np.int32).max)


@dataclass(frozen=True)
class MoveTables:
    """Per (cell, action): the next cell and whether the safety controller refuses the action."""

    next_cell: np.ndarray
    refused: np.ndarray
    lands: np.ndarray


def build_move_tables(gmap: GridMap, actions: tuple[Action, ...]) -> MoveTables:
    return MoveTables(*move_tables(gmap, actions))


def task_masker(config: TaskConfig, gmap: GridMap, moves: MoveTables) -> ActionMasker:
    """The task's action-mask rule over its move tables (the grid core and the MuJoCo task both use it)."""
    return ActionMasker(config.action_mask, moves.next_cell, moves.refused, moves.lands, home_distances(gmap))


def load_core_map(config: TaskConfig, num_envs: int, gmap: GridMap | None = None) -> GridMap:
    """The task's map (or ``gmap``), validated for the task and checked to fit in memory with ``num_envs``."""
    if gmap is None:
        return load_task_map(config, num_envs)
    validate_map(gmap, checks=task_map_checks(config, num_envs))
    return gmap


def milestone_key(milestone: float) -> str:
    """Info key of the first step at which coverage reached ``milestone`` (-1 while not reached)."""
    return f"steps_to_{milestone:.2f}"


def make_task_config(config: TaskConfig | None, overrides: dict[str, Any],
                     preset: Callable[..., TaskConfig] = task_config_for_map) -> TaskConfig:
    """An env constructor's task: ``config`` with the keyword overrides, or without a config the task its
    registered id makes, ``preset(map, **overrides)`` (so ``GridCoverageEnv(map="mahan")`` gets Mahan's pooling
    and battery range, as ``gym.make`` does). A list ``battery_range`` from a config file becomes a tuple."""
    if isinstance(overrides.get("battery_range"), list):
        overrides["battery_range"] = tuple(overrides["battery_range"])
    if config is None:
        overrides = dict(overrides)
        name = overrides.pop("map", TaskConfig.map)
        if not isinstance(name, str):
            return TaskConfig(map=name)  # raises the field's own error, naming the value
        return preset(name, **overrides)
    return config.with_overrides(**overrides) if overrides else config


def check_render_mode(render_mode: str | None, metadata: dict) -> None:
    """Gymnasium's rule: ``render_mode`` is None or one of the env's ``metadata["render_modes"]``."""
    if render_mode not in (None, *metadata["render_modes"]):
        raise ValueError(f"render_mode must be one of {metadata['render_modes']} or None, got {render_mode!r}")


@dataclass
class StepResult:
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    newly_covered: np.ndarray
    refused: np.ndarray


class CoverageTask:
    """N coverage environments on one map: the state both task cores keep. Arrays are indexed by env;
    positions are flat cells. ``battery_dtype`` is whole actions (int32) on the grid and float units in flight."""

    battery_dtype: type = np.int32

    def __init__(self, config: TaskConfig, num_envs: int, gmap: GridMap | None = None):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.config = config
        self.map = load_core_map(config, num_envs, gmap)
        self.num_envs = num_envs
        self.actions = config.actions
        self.num_actions = len(self.actions)
        self.moves = build_move_tables(self.map, self.actions)
        self.masker = task_masker(config, self.map, self.moves)
        self.coverage = CoverageTracker(layout_for(self.map, config), num_envs, config.global_pool,
                                        config.milestones)
        self.observer = ObservationBuilder(self.map, config, self.coverage.layout)
        self.landing_cells = np.flatnonzero(self.map.landing)
        self.max_steps = config.max_steps if config.max_steps is not None else NO_STEP_LIMIT
        self.starts = EpisodeStarts(config, self.map, num_envs)
        self._obs = self.observer.allocate(num_envs)
        self.pos = np.zeros(num_envs, dtype=np.int64)
        self.battery = np.zeros(num_envs, dtype=self.battery_dtype)
        self.steps = np.zeros(num_envs, dtype=np.int32)
        self.landed = np.zeros(num_envs, dtype=bool)
        self.crashed = np.zeros(num_envs, dtype=bool)
        self.done = np.ones(num_envs, dtype=bool)
        self.safety_activations = np.zeros(num_envs, dtype=np.int32)
        self.return_reward = np.zeros(num_envs, dtype=np.float64)
        self.start_cell = np.zeros(num_envs, dtype=np.int64)
        self.start_battery = np.zeros(num_envs, dtype=np.int32)
        self._milestone_keys = [milestone_key(m) for m in config.milestones]

    def seed(self, seed: SeedArg) -> None:
        """Env i draws from its own generator: seeded ``seed + i`` for an int, as gymnasium vector envs do,
        ``seed[i]`` for a list (None keeps env i's generator), or the i-th child of a ``SeedSequence`` (see
        :meth:`EpisodeStarts.seed`); one seed gives the grid core's env 0 and the MuJoCo task the same episodes."""
        self.starts.seed(seed)

    def _begin_episodes(self, envs: np.ndarray) -> None:
        """Draw the next episode of each of ``envs`` (an int64 array, not empty) and clear its state."""
        self.battery[envs], self.pos[envs] = self.starts.draw(envs)
        self.start_battery[envs], self.start_cell[envs] = self.battery[envs], self.pos[envs]
        self.steps[envs] = 0
        self.landed[envs] = False
        self.crashed[envs] = False
        self.done[envs] = False
        self.safety_activations[envs] = 0
        self.return_reward[envs] = 0.0
        self.coverage.reset(envs, self.starts.targets(envs))

    def observe_one(self, env: int = 0) -> dict[str, np.ndarray]:
        """Env ``env``'s observation as fresh arrays: what a single gymnasium env returns (the batched buffers
        of :meth:`observe` are overwritten by the next step)."""
        return self.observer.build_one(int(self.pos[env]), self.coverage, env, self.battery[env].item())

    def read_metrics(self, take: Callable[[np.ndarray], Any]) -> dict[str, Any]:
        """The one list of per-episode metrics (uavSim's names where they exist), each state array read with
        ``take``: one env's Python scalar (:meth:`metrics_of`, the per-step info) or the batch's own copy
        (:meth:`metrics`). The arithmetic is the same on both (true division, float times bool), so the two agree
        bit for bit; a metric added here is in both and in every env's ``info``."""
        coverage, width = self.coverage, self.map.shape[1]
        rate = take(coverage.covered) / take(coverage.total)
        landed = take(self.landed)
        metrics = {
            "coverage": rate, "landed": landed, "crashed": take(self.crashed), "cral": rate * landed,
            "steps": take(self.steps), "battery": take(self.battery),
            "safety_activations": take(self.safety_activations), "return": take(self.return_reward),
            "start_row": take(self.start_cell // width), "start_col": take(self.start_cell % width),
            "start_battery": take(self.start_battery),
        }
        for k, key in enumerate(self._milestone_keys):
            metrics[key] = take(coverage.milestone_step[:, k])
        return metrics

    def metrics(self) -> dict[str, np.ndarray]:
        """Per-env episode metrics, (N,) arrays of their own."""
        return self.read_metrics(np.copy)

    def metrics_of(self, env: int) -> dict[str, float | int | bool]:
        """The :meth:`metrics` of one env as Python scalars, and its start as ``start_cell``: the (row, col) pair
        :attr:`TaskConfig.start_cell <hrgl_bench.envs.config.TaskConfig.start_cell>` takes."""
        metrics = self.read_metrics(lambda column: column.item(env))
        metrics["start_cell"] = (metrics["start_row"], metrics["start_col"])
        return metrics

    def cell_of(self, env: int) -> tuple[int, int]:
        return self.map.cell_of(int(self.pos[env]))
