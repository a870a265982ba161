"""The map of a task: loaded and validated for that task, its sizes and memory checked before anything big
is built (:mod:`hrgl_bench.envs.sizing`)."""

from __future__ import annotations

from dataclasses import replace
from functools import partial
from typing import Any

from hrgl_bench.envs.config import TaskConfig, task_config_for_map
from hrgl_bench.envs.sizing import check_core_fits
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.loader import load_map
from hrgl_bench.maps.shipped import MAP_PRESETS, preset_for_size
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


def own_map_task(map_spec: Any, *, cap_steps: bool = True, **overrides: Any) -> tuple[TaskConfig, GridMap]:
    """The task of ``hrgl_bench/GridCoverage-v0`` (and ``QuadrotorCoverage-v0``) on any map, and the map: a shipped
    map's own preset, any other map's from its size (:func:`~hrgl_bench.maps.shipped.preset_for_size`), then
    ``overrides``; with ``cap_steps`` (the grid's ids) ``max_steps`` the largest battery unless given. The map is
    loaded once, to learn its size, and handed back so that the env need not load it again."""
    if isinstance(map_spec, str) and map_spec.lower() in MAP_PRESETS:
        config = task_config_for_map(map_spec, **overrides)
        gmap = load_task_map(config)
    else:
        gmap = load_task_map(TaskConfig(map=map_spec).with_overrides(**overrides))
        size = preset_for_size(gmap.shape)
        config = TaskConfig(map=map_spec, global_pool=size.global_pool,
                            battery_range=size.battery_range).with_overrides(**overrides)
    if cap_steps and config.max_steps is None:
        config = replace(config, max_steps=config.battery_range[1])
    return config, gmap
