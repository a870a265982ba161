"""The quadrotor coverage task as a ``dm_env.Environment``, in dm_control's conventions.

As in ``dm_control.rl.control.Environment``: ``physics`` is the task's ``dm_control.mjcf.Physics`` (so
``physics.named.data.qpos`` and friends work), observations are an ``OrderedDict`` of numpy arrays, the specs are
``dm_env.specs`` objects, ``step()`` on a fresh environment or after a ``LAST`` step starts a new episode (its
action ignored), a termination has discount 0 and a truncation (divergence, ``max_steps``) discount 1.
``control_timestep()`` is the step period, the duration of one reference action. The episode's metrics (the
gymnasium env's ``info``) are :meth:`QuadrotorCoverageDmEnv.metrics`.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import dm_env
import gymnasium as gym
import numpy as np
from dm_env import specs

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.quadrotor.config import ActionMode, QuadrotorConfig, split_overrides
from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask
from hrgl_bench.envs.task import make_task_config
from hrgl_bench.maps.gridmap import GridMap


def box_spec(space: gym.spaces.Box, name: str) -> specs.BoundedArray:
    """The dm_env spec of a gymnasium Box (same shape, dtype and bounds)."""
    return specs.BoundedArray(space.shape, space.dtype, space.low, space.high, name=name)


class QuadrotorCoverageDmEnv(dm_env.Environment):
    """:class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask` behind the ``dm_env`` interface.

    Keyword arguments are :class:`~hrgl_bench.envs.config.TaskConfig` or
    :class:`~hrgl_bench.envs.quadrotor.config.QuadrotorConfig` fields; ``seed`` seeds the episode draws.
    """

    def __init__(self, config: TaskConfig | None = None, quadrotor: QuadrotorConfig | None = None, *,
                 seed: int | None = None, gmap: GridMap | None = None, **overrides: Any):
        task_overrides, quad_overrides = split_overrides(overrides)
        self.task = QuadrotorCoverageTask(make_task_config(config, task_overrides),
                                          (quadrotor or QuadrotorConfig()).with_overrides(**quad_overrides),
                                          seed=seed, gmap=gmap)
        space = self.task.observation_space()
        self._observation_spec = OrderedDict((key, box_spec(space[key], key)) for key in space.spaces)
        if self.task.mode is ActionMode.WAYPOINT:
            self._action_spec = box_spec(self.task.action_space(), "action")
        else:
            self._action_spec = specs.DiscreteArray(self.task.num_actions, dtype=np.int64, name="action")
        self._reset_next_step = True

    @property
    def physics(self):
        """The ``dm_control.mjcf.Physics`` the task flies in."""
        return self.task.physics

    def control_timestep(self) -> float:
        """Seconds of simulated time in one reference action (the step period)."""
        return self.task.calibration.step_period

    def reset(self) -> dm_env.TimeStep:
        self._reset_next_step = False
        return dm_env.restart(self._observation(self.task.reset()))

    def step(self, action) -> dm_env.TimeStep:
        if self._reset_next_step:
            return self.reset()
        reward, terminated, truncated = self.task.step_one(action)
        observation = self._observation(self.task.observe())
        if terminated:
            self._reset_next_step = True
            return dm_env.termination(reward, observation)
        if truncated:
            self._reset_next_step = True
            return dm_env.truncation(reward, observation)
        return dm_env.transition(reward, observation)

    def _observation(self, obs: dict[str, np.ndarray]) -> OrderedDict:
        return OrderedDict((key, obs[key][0].copy()) for key in self._observation_spec)

    def metrics(self) -> dict[str, Any]:
        """The current episode's metrics and termination reason (the gymnasium env's ``info``)."""
        return self.task.metrics_of(0)

    def observation_spec(self) -> OrderedDict:
        return self._observation_spec

    def action_spec(self) -> specs.BoundedArray:
        return self._action_spec

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float64, name="reward")

    def discount_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((), np.float64, 0.0, 1.0, name="discount")

    def close(self) -> None:
        self.task.close()
