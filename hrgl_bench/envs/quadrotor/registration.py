"""Gymnasium ids of the quadrotor variant: ``hrgl_bench/QuadrotorCoverage-<Map>-v0`` for every shipped map.

Entry points are strings naming :mod:`hrgl_bench.envs.quadrotor.make`'s factories, so registering imports
neither MuJoCo nor dm_control; ``gym.make`` imports them when an env is first made.
"""

from __future__ import annotations

import gymnasium as gym

from hrgl_bench.maps.shipped import SHIPPED_MAPS

NAMESPACE = "hrgl_bench"
MAKE = "hrgl_bench.envs.quadrotor.make"
"""The module of the factories the ids name (it imports MuJoCo and dm_control)."""


def quadrotor_env_id(map_name: str) -> str:
    return f"{NAMESPACE}/QuadrotorCoverage-{map_name.capitalize()}-v0"


OWN_MAP_ID = f"{NAMESPACE}/QuadrotorCoverage-v0"
"""The quadrotor id for a map of one's own: its preset from its size, as ``hrgl_bench/GridCoverage-v0``'s."""


def register_quadrotor_envs() -> None:
    if OWN_MAP_ID not in gym.registry:
        gym.register(id=OWN_MAP_ID, entry_point=f"{MAKE}:make_own_map_quadrotor_env")
    for name in SHIPPED_MAPS:
        env_id = quadrotor_env_id(name)
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{MAKE}:make_quadrotor_env", kwargs={"map_name": name})
