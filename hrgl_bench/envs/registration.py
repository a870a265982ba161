"""Gymnasium ids for every shipped map: ``hrgl_bench/GridCoverage-<Map>-v0``.

Registering runs on ``import hrgl_bench``; as with gymnasium's string entry points, the env module (the
grid core, its maps and scipy) loads only when an env is first made, so the two factories import it then."""

from __future__ import annotations

import gymnasium as gym

from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.quadrotor.registration import register_quadrotor_envs
from hrgl_bench.maps.shipped import SHIPPED_MAPS

NAMESPACE = "hrgl_bench"


def grid_env_id(map_name: str) -> str:
    return f"{NAMESPACE}/GridCoverage-{map_name.capitalize()}-v0"


def _make_grid_env(map_name: str, **kwargs):
    from hrgl_bench.envs.grid.env import GridCoverageEnv  # costly: loaded at the first gym.make (see above)

    render_mode = kwargs.pop("render_mode", None)
    return GridCoverageEnv(task_config_for_map(map_name, **kwargs), render_mode=render_mode)


def _make_grid_vector_env(map_name: str, num_envs: int = 1, copy: bool = True, **kwargs):
    """``gym.make_vec``'s entry point: ``copy`` (default True) as in gymnasium's vector envs; the rest are
    TaskConfig fields. gymnasium refuses ``vector_kwargs`` for a vector entry point, so ``copy`` is a keyword."""
    from hrgl_bench.envs.grid.env import GridCoverageVectorEnv  # costly: loaded at the first make_vec

    kwargs.pop("vectorization_mode", None)
    kwargs.pop("vector_kwargs", None)
    render_mode = kwargs.pop("render_mode", None)
    return GridCoverageVectorEnv(num_envs, task_config_for_map(map_name, **kwargs), copy=copy,
                                 render_mode=render_mode)


def register_envs() -> None:
    for name in SHIPPED_MAPS:
        env_id = grid_env_id(name)
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=f"{__name__}:_make_grid_env",
                     vector_entry_point=f"{__name__}:_make_grid_vector_env", kwargs={"map_name": name})
    register_quadrotor_envs()
