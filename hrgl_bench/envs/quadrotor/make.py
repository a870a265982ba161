"""The factories behind the quadrotor's Gymnasium ids (:mod:`hrgl_bench.envs.quadrotor.registration` names them by
string: this module, with MuJoCo and dm_control, loads at the first ``gym.make``)."""

from __future__ import annotations

from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.quadrotor.config import split_overrides
from hrgl_bench.envs.quadrotor.env import QuadrotorCoverageEnv
from hrgl_bench.envs.quadrotor.registration import OWN_MAP_ID
from hrgl_bench.envs.task_map import own_map_task


def make_quadrotor_env(map_name: str, **kwargs):
    """The registered env: the map's preset task (:data:`~hrgl_bench.envs.config.MAP_PRESETS`) with any
    TaskConfig or QuadrotorConfig field overridden by keyword (or a whole ``quadrotor=QuadrotorConfig(...)``)."""
    render_mode = kwargs.pop("render_mode", None)
    quadrotor = kwargs.pop("quadrotor", None)
    task_overrides, quad_overrides = split_overrides(kwargs)
    return QuadrotorCoverageEnv(task_config_for_map(map_name, **task_overrides), quadrotor,
                                render_mode=render_mode, **quad_overrides)


def make_own_map_quadrotor_env(**kwargs):
    """:data:`OWN_MAP_ID`'s env: ``map=`` required; the map's task as the grid's own-map id makes it (without the
    grid's step cap: a hover costs less than a unit), with TaskConfig and QuadrotorConfig fields by keyword."""
    if "map" not in kwargs:
        raise TypeError(f"{OWN_MAP_ID} needs map=...: a .txt or uavSim .png path, a generated:HxW:seed=S spec or a "
                        "shipped map's name")
    render_mode = kwargs.pop("render_mode", None)
    quadrotor = kwargs.pop("quadrotor", None)
    task_overrides, quad_overrides = split_overrides(kwargs)
    config, gmap = own_map_task(task_overrides.pop("map"), cap_steps=False, **task_overrides)
    return QuadrotorCoverageEnv(config, quadrotor, render_mode=render_mode, gmap=gmap, **quad_overrides)
