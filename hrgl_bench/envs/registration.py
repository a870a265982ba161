"""Gymnasium ids for every shipped map, ``hrgl_bench/GridCoverage-<Map>-v0``, and ``hrgl_bench/GridCoverage-v0`` for
a map of one's own (``map=`` required; its preset from its size).

Registering runs on ``import hrgl_bench``. The entry points are strings naming the factories in
:mod:`hrgl_bench.envs.grid.make`, so the env module (the grid core, its maps and scipy) loads only when an env is
first made."""

from __future__ import annotations

import gymnasium as gym

from hrgl_bench.envs.config import grid_task_for_map
from hrgl_bench.envs.quadrotor.registration import register_quadrotor_envs
from hrgl_bench.maps.shipped import SHIPPED_MAPS

NAMESPACE = "hrgl_bench"
MAKE = "hrgl_bench.envs.grid.make"
"""The module of the factories the ids name."""


def grid_env_id(map_name: str) -> str:
    return f"{NAMESPACE}/GridCoverage-{map_name.capitalize()}-v0"


OWN_MAP_ID = f"{NAMESPACE}/GridCoverage-v0"
"""The id for a map of one's own: ``gym.make(OWN_MAP_ID, map=...)`` takes the map's preset from its size."""


def register_envs() -> None:
    for name in SHIPPED_MAPS:
        env_id = grid_env_id(name)
        if env_id in gym.registry:
            continue
        # The real bound (the preset's largest battery), so TimeLimit-aware code reads the core's own limit.
        gym.register(id=env_id, entry_point=f"{MAKE}:make_grid_env",
                     vector_entry_point=f"{MAKE}:make_grid_vector_env", kwargs={"map_name": name},
                     max_episode_steps=grid_task_for_map(name).max_steps)
    if OWN_MAP_ID not in gym.registry:
        # No max_episode_steps: it depends on the map; the task's own max_steps (its largest battery) ends episodes.
        gym.register(id=OWN_MAP_ID, entry_point=f"{MAKE}:make_own_map_env",
                     vector_entry_point=f"{MAKE}:make_own_map_vector_env")
    register_quadrotor_envs()
