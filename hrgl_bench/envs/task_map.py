"""The map of a task: loaded and validated for that task, its sizes and memory checked before anything big
is built (:mod:`hrgl_bench.envs.sizing`)."""

from __future__ import annotations

from functools import partial

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.sizing import check_core_fits
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.loader import load_map
from hrgl_bench.maps.validation import MapChecks, validate_map


def task_map_checks(config: TaskConfig, num_envs: int = 1) -> MapChecks:
    """The checks a :class:`~hrgl_bench.envs.config.TaskConfig` implies, for a core of ``num_envs``."""
    fits = partial(_fits, config=config, num_envs=num_envs)
    return MapChecks(config.sensor_half_size, config.line_of_sight, not config.random_targets, config.start_cell,
                     fits)


def _fits(shape: tuple[int, int], source: str, *, config: TaskConfig, num_envs: int) -> None:
    check_core_fits(shape, config, num_envs, source)


def load_task_map(config: TaskConfig, num_envs: int = 1) -> GridMap:
    """The map of a :class:`~hrgl_bench.envs.config.TaskConfig`, validated for that task with ``num_envs``."""
    checks = task_map_checks(config, num_envs)
    gmap = load_map(config.map, target_map=config.target_map, checks=checks)
    if str(config.map).lower().startswith("generated:"):
        validate_map(gmap, checks=checks)
    return gmap
