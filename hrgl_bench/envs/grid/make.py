"""The factories behind the grid's Gymnasium ids (:mod:`hrgl_bench.envs.registration` names them by string, so
this module, and the grid core with it, loads at the first ``gym.make`` or ``gym.make_vec``)."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym

from hrgl_bench.envs.config import grid_task_for_map
from hrgl_bench.envs.grid.env import GridCoverageEnv, GridCoverageVectorEnv
from hrgl_bench.envs.registration import OWN_MAP_ID, grid_env_id
from hrgl_bench.envs.task_map import own_map_task
from hrgl_bench.maps.shipped import SHIPPED_MAPS


def _warn_if_foreign(map_name: str, kwargs: dict) -> None:
    """A map path on a shipped map's id keeps that map's preset: said once, naming the id that fits it."""
    other = kwargs.get("map")
    if isinstance(other, str) and other.lower() != map_name and other.lower() not in SHIPPED_MAPS:
        preset = grid_task_for_map(map_name)
        gym.logger.warn(f"{grid_env_id(map_name)} with map={other!r}: the task keeps {map_name}'s preset "
                        f"(global_pool {preset.global_pool}, battery_range {preset.battery_range}); "
                        f"gym.make({OWN_MAP_ID!r}, map=...) takes one from the map's own size")


def make_grid_env(map_name: str, **kwargs):
    """``gym.make``'s entry point of a shipped map's id: the map's preset with TaskConfig fields by keyword."""
    _warn_if_foreign(map_name, kwargs)
    render_mode = kwargs.pop("render_mode", None)
    config = grid_task_for_map(map_name, **kwargs)
    # gym.make wraps this env in a TimeLimit at the spec's limit unless the caller passed max_episode_steps,
    # which the entry point cannot see: hence "unless".
    registered = grid_task_for_map(map_name).max_steps
    if config.max_steps > registered:
        gym.logger.warn(f"{grid_env_id(map_name)}: this task's episodes last up to {config.max_steps} steps, but "
                        f"gym.make truncates them at the id's max_episode_steps={registered} unless you pass "
                        f"max_episode_steps={config.max_steps} (or -1) to gym.make too")
    return GridCoverageEnv(config, render_mode=render_mode)


def make_grid_vector_env(map_name: str, num_envs: int = 1, copy: bool = True, **kwargs):
    """``gym.make_vec``'s entry point: ``copy`` (default True) and ``autoreset_mode`` as in gymnasium's vector
    envs; the rest are TaskConfig fields. gymnasium refuses ``vector_kwargs`` for a vector entry point, so both
    are keywords.
    ``max_episode_steps`` (make_vec passes the spec's, or the caller's) truncates as gym.make's TimeLimit does the
    single env: episodes end at the smaller of it and the task's ``max_steps``."""
    options = _vector_options(kwargs)
    _warn_if_foreign(map_name, kwargs)
    config = grid_task_for_map(map_name, **kwargs)
    limit = options.limit
    # The spec's own limit, cutting a longer task the caller asked for (a limit they chose is theirs).
    if limit is not None and limit == grid_task_for_map(map_name).max_steps < config.max_steps:
        gym.logger.warn(f"{grid_env_id(map_name)}: this task's episodes last up to {config.max_steps} steps, "
                        f"but max_episode_steps={limit} truncates them sooner; pass "
                        f"max_episode_steps={config.max_steps} to make_vec to keep them whole")
    return options.make(num_envs, config, copy)


@dataclass(frozen=True)
class _VectorOptions:
    """What ``gym.make_vec`` passes to a vector entry point beside the task's fields."""

    render_mode: str | None
    autoreset: dict
    limit: int | None
    """``max_episode_steps``; None for none (gymnasium's -1 included)."""

    def make(self, num_envs: int, config, copy: bool, gmap=None) -> GridCoverageVectorEnv:
        if self.limit is not None:
            config = config.with_overrides(max_steps=min(config.max_steps, self.limit))
        return GridCoverageVectorEnv(num_envs, config, copy=copy, render_mode=self.render_mode, gmap=gmap,
                                     **self.autoreset)


def _vector_options(kwargs: dict) -> _VectorOptions:
    """Pop make_vec's own keywords from ``kwargs``, leaving the task's fields (gymnasium refuses
    ``vector_kwargs`` for a vector entry point and passes ``vectorization_mode`` along)."""
    kwargs.pop("vectorization_mode", None)
    kwargs.pop("vector_kwargs", None)
    render_mode = kwargs.pop("render_mode", None)
    autoreset = {"autoreset_mode": kwargs.pop("autoreset_mode")} if "autoreset_mode" in kwargs else {}
    limit = kwargs.pop("max_episode_steps", None)
    return _VectorOptions(render_mode, autoreset, None if limit == -1 else limit)  # -1: no limit, as gym.make


def _own_map(kwargs: dict) -> tuple:
    if "map" not in kwargs:
        raise TypeError(f"{OWN_MAP_ID} needs map=...: a .txt or uavSim .png path, a generated:HxW:seed=S spec or a "
                        "shipped map's name")
    return own_map_task(kwargs.pop("map"), **kwargs)


def make_own_map_env(**kwargs):
    """``gym.make``'s entry point of :data:`OWN_MAP_ID`: ``map=`` required, its preset from its size."""
    render_mode = kwargs.pop("render_mode", None)
    config, gmap = _own_map(kwargs)
    return GridCoverageEnv(config, render_mode=render_mode, gmap=gmap)


def make_own_map_vector_env(num_envs: int = 1, copy: bool = True, **kwargs):
    """``gym.make_vec``'s entry point of :data:`OWN_MAP_ID` (the options of :func:`make_grid_vector_env`)."""
    options = _vector_options(kwargs)
    config, gmap = _own_map(kwargs)
    return options.make(num_envs, config, copy, gmap)
