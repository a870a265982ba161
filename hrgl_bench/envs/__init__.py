"""Environments: the grid core, the shared observation builder, and the MuJoCo quadrotor variant."""

from hrgl_bench.envs.config import Action, RewardConfig, TaskConfig, task_config_for_map
from hrgl_bench.envs.registration import grid_env_id, register_envs
from hrgl_bench.maps.gridmap import GridMap, MapError

register_envs()

# The map loader is hrgl_bench.maps.loader's: not imported here, because it brings scipy and numba, which
# `import hrgl_bench` (every --help) does without.
__all__ = ["Action", "GridMap", "MapError", "RewardConfig", "TaskConfig", "grid_env_id", "register_envs",
           "task_config_for_map"]
