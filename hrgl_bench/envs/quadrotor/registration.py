"""Gymnasium ids of the quadrotor variant: ``hrgl_bench/QuadrotorCoverage-<Map>-v0`` for every shipped map.

Entry points are strings, so registering imports neither MuJoCo nor dm_control; ``gym.make`` imports the env
module when an env is first made.
"""

from __future__ import annotations

import gymnasium as gym

from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.maps.shipped import SHIPPED_MAPS

NAMESPACE = "hrgl_bench"


def quadrotor_env_id(map_name: str) -> str:
    return f"{NAMESPACE}/QuadrotorCoverage-{map_name.capitalize()}-v0"


def make_quadrotor_env(map_name: str, **kwargs):
    """The registered env: the map's preset task (:data:`~hrgl_bench.envs.config.MAP_PRESETS`) with any
    TaskConfig or QuadrotorConfig field overridden by keyword (or a whole ``quadrotor=QuadrotorConfig(...)``)."""
    from hrgl_bench.envs.quadrotor.config import split_overrides
    from hrgl_bench.envs.quadrotor.env import QuadrotorCoverageEnv

    render_mode = kwargs.pop("render_mode", None)
    quadrotor = kwargs.pop("quadrotor", None)
    task_overrides, quad_overrides = split_overrides(kwargs)
    return QuadrotorCoverageEnv(task_config_for_map(map_name, **task_overrides), quadrotor,
                                render_mode=render_mode, **quad_overrides)


def register_quadrotor_envs() -> None:
    for name in SHIPPED_MAPS:
        env_id = quadrotor_env_id(name)
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{__name__}:make_quadrotor_env", kwargs={"map_name": name})
