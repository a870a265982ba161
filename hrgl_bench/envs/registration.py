"""Gymnasium ids for every shipped map: ``hrgl_bench/GridCoverage-<Map>-v0``.

Registering runs on ``import hrgl_bench``; as with gymnasium's string entry points, the env module (the
grid core, its maps and scipy) loads only when an env is first made, so the two factories import it then."""

from __future__ import annotations

import gymnasium as gym

from hrgl_bench.envs.config import grid_task_for_map
from hrgl_bench.envs.quadrotor.registration import register_quadrotor_envs
from hrgl_bench.maps.shipped import SHIPPED_MAPS

NAMESPACE = "hrgl_bench"


def grid_env_id(map_name: str) -> str:
    return f"{NAMESPACE}/GridCoverage-{map_name.capitalize()}-v0"


def _make_grid_env(map_name: str, **kwargs):
    from hrgl_bench.envs.grid.env import GridCoverageEnv  # costly: loaded at the first gym.make (see above)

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


def _make_grid_vector_env(map_name: str, num_envs: int = 1, copy: bool = True, **kwargs):
    """``gym.make_vec``'s entry point: ``copy`` (default True) and ``autoreset_mode`` as in gymnasium's vector
    envs; the rest are TaskConfig fields. gymnasium refuses ``vector_kwargs`` for a vector entry point, so both
    are keywords.
    ``max_episode_steps`` (make_vec passes the spec's, or the caller's) truncates as gym.make's TimeLimit does the
    single env: episodes end at the smaller of it and the task's ``max_steps``."""
    from hrgl_bench.envs.grid.env import GridCoverageVectorEnv  # costly: loaded at the first make_vec

    kwargs.pop("vectorization_mode", None)
    kwargs.pop("vector_kwargs", None)
    render_mode = kwargs.pop("render_mode", None)
    autoreset = {"autoreset_mode": kwargs.pop("autoreset_mode")} if "autoreset_mode" in kwargs else {}
    limit = kwargs.pop("max_episode_steps", None)
    config = grid_task_for_map(map_name, **kwargs)
    if limit is not None and limit != -1:  # -1: no limit, as gym.make reads it
        # The spec's own limit, cutting a longer task the caller asked for (a limit they chose is theirs).
        if limit == grid_task_for_map(map_name).max_steps < config.max_steps:
            gym.logger.warn(f"{grid_env_id(map_name)}: this task's episodes last up to {config.max_steps} steps, "
                            f"but max_episode_steps={limit} truncates them sooner; pass "
                            f"max_episode_steps={config.max_steps} to make_vec to keep them whole")
        config = config.with_overrides(max_steps=min(config.max_steps, limit))
    return GridCoverageVectorEnv(num_envs, config, copy=copy, render_mode=render_mode, **autoreset)


def register_envs() -> None:
    for name in SHIPPED_MAPS:
        env_id = grid_env_id(name)
        if env_id in gym.registry:
            continue
        # The real bound (the preset's largest battery), so TimeLimit-aware code reads the core's own limit.
        gym.register(id=env_id, entry_point=f"{__name__}:_make_grid_env",
                     vector_entry_point=f"{__name__}:_make_grid_vector_env", kwargs={"map_name": name},
                     max_episode_steps=grid_task_for_map(name).max_steps)
    register_quadrotor_envs()
