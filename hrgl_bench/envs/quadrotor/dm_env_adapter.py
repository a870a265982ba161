"""The quadrotor coverage task as a ``dm_env.Environment``, in dm_control's conventions.

As in ``dm_control.rl.control.Environment``: ``physics`` is the task's ``dm_control.mjcf.Physics`` (so
``physics.named.data.qpos`` and friends work), observations are an ``OrderedDict`` of numpy arrays, the specs are
``dm_env.specs`` objects, ``step()`` on a fresh environment or after a ``LAST`` step starts a new episode (its
action ignored), a termination has discount 0 and a truncation (divergence, ``max_steps``) discount 1.
``control_timestep()`` is the step period, the duration of one reference action. The episode's metrics (the
gymnasium env's ``info``) are :meth:`QuadrotorCoverageDmEnv.metrics`.

An action flies for seconds (a cell move of the reference vehicle is 3.6 s of simulated time), so a viewer that
draws the physics after each step, as ``dm_control.viewer`` does, shows the vehicle jump from cell to cell.
``control_substep=0.1`` (seconds) cuts each action into slices of that much flight: a step then ends after at
most that long, the action in flight goes on over the next steps (the actions passed meanwhile are ignored;
:attr:`QuadrotorCoverageDmEnv.action_in_flight` says when the next one is taken), and ``control_timestep()`` is
the slice, so the viewer plays the flight at its pace. The slices of one action return reward 0 and the last
finished action's observation; the action's reward, termination and observation come with its last slice, so an
episode's return and its sequence of observations are those of the unsliced env.
"""

from __future__ import annotations

import queue
import threading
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
                 seed: int | None = None, gmap: GridMap | None = None, control_substep: float | None = None,
                 **overrides: Any):
        if control_substep is not None and (isinstance(control_substep, bool)
                                            or not isinstance(control_substep, int | float) or not control_substep > 0):
            raise ValueError(f"control_substep must be a positive number of seconds (or None), got {control_substep!r}")
        task_overrides, quad_overrides = split_overrides(overrides)
        self.task = QuadrotorCoverageTask(make_task_config(config, task_overrides),
                                          (quadrotor or QuadrotorConfig()).with_overrides(**quad_overrides),
                                          seed=seed, gmap=gmap)
        space = self.task.observation_space()
        self._observation_spec = OrderedDict((key, box_spec(space[key], key)) for key in space.spaces)
        if self.task.mode is not ActionMode.DISCRETE:
            self._action_spec = box_spec(self.task.action_space(), "action")
        else:
            self._action_spec = specs.DiscreteArray(self.task.num_actions, dtype=np.int64, name="action")
        self._reset_next_step = True
        self._flight = None if control_substep is None else SlicedFlight(self.task, float(control_substep))
        self._last_observation: OrderedDict | None = None

    @property
    def action_in_flight(self) -> bool:
        """With ``control_substep``: an action is still flying, so the next ``step`` continues it (its action
        argument is ignored). Always False without it."""
        return self._flight is not None and self._flight.flying

    @property
    def physics(self):
        """The ``dm_control.mjcf.Physics`` the task flies in."""
        return self.task.physics

    def control_timestep(self) -> float:
        """Seconds of simulated time in one step: one reference action (the step period), or the
        ``control_substep`` slice."""
        return self.task.calibration.step_period if self._flight is None else self._flight.seconds

    def reset(self) -> dm_env.TimeStep:
        if self._flight is not None:
            self._flight.land_at_once()
        self._reset_next_step = False
        self._last_observation = self._observation(self.task.reset())
        return dm_env.restart(self._last_observation)

    def step(self, action) -> dm_env.TimeStep:
        if self._reset_next_step:
            return self.reset()
        if self._flight is None:
            reward, terminated, truncated = self.task.step_one(action)
        else:
            outcome = self._flight.advance(action)
            if outcome is None:  # the action flies on: a slice of flight, nothing to score yet
                return dm_env.transition(0.0, self._last_observation)
            reward, terminated, truncated = outcome
        observation = self._last_observation = self._observation(self.task.observe())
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
        if self._flight is not None:
            self._flight.land_at_once()
        self.task.close()


class SlicedFlight:
    """One action's flight (:meth:`QuadrotorCoverageTask.step_one`) in slices of ``seconds`` of simulated time.

    The task flies the whole action in one call, so the call runs in a worker thread that a tick hook holds every
    ``seconds``; the two threads hand the task to each other (one of them runs at a time), so MuJoCo's data is
    never touched by both."""

    def __init__(self, task: QuadrotorCoverageTask, seconds: float):
        self.task, self.seconds = task, seconds
        self._reports: queue.Queue = queue.Queue()
        self._resume = threading.Event()
        self._worker: threading.Thread | None = None
        self._until = 0.0
        self._unheld = False
        task.tick_hooks.append(self._tick)

    @property
    def flying(self) -> bool:
        return self._worker is not None

    def advance(self, action) -> tuple[float, bool, bool] | None:
        """Fly on for one slice (starting ``action`` if none is in flight); the action's ``(reward, terminated,
        truncated)`` when it ended in this slice, else None."""
        if self._worker is None:
            self._until = float(self.task.data.time) + self.seconds
            self._worker = threading.Thread(target=self._fly, args=(action,), daemon=True,
                                            name="hrgl-bench sliced flight")
            self._worker.start()
        else:
            self._until += self.seconds
            self._resume.set()
        return self._next_report()

    def land_at_once(self) -> None:
        """Let an action in flight finish unheld (before a reset or close): its outcome is dropped."""
        if self._worker is None:
            return
        self._unheld = True
        self._resume.set()
        try:
            while self._next_report() is None:
                pass
        finally:
            self._unheld = False

    def _next_report(self) -> tuple[float, bool, bool] | None:
        kind, value = self._reports.get()
        if kind == "held":
            return None
        self._worker.join()
        self._worker = None
        if kind == "error":
            raise value
        return value

    def _fly(self, action) -> None:
        try:
            self._reports.put(("done", self.task.step_one(action)))
        except BaseException as exc:  # noqa: BLE001 -- handed to the caller's thread, raised there
            self._reports.put(("error", exc))

    def _tick(self, task) -> None:
        if self._unheld or threading.current_thread() is not self._worker:
            return
        if float(task.data.time) + 1e-9 >= self._until:
            self._resume.clear()
            self._reports.put(("held", None))
            self._resume.wait()
