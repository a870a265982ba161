"""The gymnasium env of the quadrotor variant: :class:`QuadrotorCoverageEnv` over one
:class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask`."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.quadrotor.config import ActionMode, QuadrotorConfig, split_overrides
from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask
from hrgl_bench.envs.task import check_render_mode, make_task_config
from hrgl_bench.maps.gridmap import GridMap


class QuadrotorCoverageEnv(gym.Env):
    """UAV coverage path planning flown by a MuJoCo quadrotor: the grid's task
    (:class:`~hrgl_bench.envs.grid.env.GridCoverageEnv`) in continuous flight.

    ## Description

    The vehicle must see as many target cells as its nadir camera can, then land on a landing zone before the
    battery runs out. Flight, sensing and the hooks for disturbances are described in
    :mod:`~hrgl_bench.envs.quadrotor.task`, the energy model and the battery's units in
    :mod:`~hrgl_bench.envs.quadrotor.energy`.

    ## Action Space

    ``action_mode="discrete"`` (the default): the grid's ``Discrete(6)`` (``Discrete(5)`` without hover). Each
    action moves the waypoint one cell from the cell the vehicle is in (the grid's move table, so moves into
    obstacles, NFZs or off the map are refused as safety activations), hovers, or lands (refused off a landing
    cell). A move flies to the new cell's centre at the nominal altitude and ends on arrival
    (``arrival_tolerance``, ``arrival_speed``) or after ``timeout_factor`` step periods. HOVER and refused actions
    hold the cell's centre for one step period. LAND descends onto the pad. The step period is the time of a
    reference one-cell move.

    ``action_mode="waypoint"``: ``Box(-1, 1, (3,))``, an offset from the vehicle's position, scaled by
    ``waypoint_reach`` cells horizontally and ``waypoint_climb`` metres vertically; the target is clamped to the
    map's cell centres and to heights ``[0, max_altitude]`` (0 descends to the ground: a landing on a pad, a crash
    elsewhere). No safety controller: collisions are possible. The step ends on arrival or after
    ``timeout_factor * max(1, waypoint_reach)`` step periods.

    ``action_mode="route"``: ``Box((16, 4))``, up to 16 leg ends ``(x, y, z, pass radius)`` in world metres (rows
    past the last repeat it), flown in turn without stopping at a leg end whose pass radius is positive; the step
    counts one step per cell entered and ends on arrival at the last. This is how the waypoint low level
    (:mod:`~hrgl_bench.envs.quadrotor.routes`, :class:`~hrgl_bench.transfer.policy.SubgoalRoutePolicy`) flies the
    high level's subgoals; no safety controller either.

    Out-of-range, NaN or infinite actions raise ``ValueError``.

    ## Observation Space

    The grid's ``local``, ``global``, ``battery`` and ``position`` (identical keys, shapes and dtypes, built by the
    same :class:`~hrgl_bench.envs.observation.ObservationBuilder` from the vehicle's cell), plus ``vehicle``:
    float32 (13,), the free joint's position (3, world m), orientation quaternion (4, w x y z), linear velocity
    (3, world m/s) and angular velocity (3, body rad/s).

    ## Rewards

    The grid's (:class:`~hrgl_bench.envs.config.RewardConfig`): ``coverage`` per newly covered target, ``step``
    per action that does not end landed, ``blocked`` per refused action and per NFZ entry, ``crash`` on a crash.

    ## Starting State

    Hovering at the nominal altitude over a landing cell drawn like the grid's start, with a battery drawn from
    ``battery_range`` (the same draws, in the same order, as the grid core: one seed gives both variants the same
    start, battery and targets).

    ## Episode End

    * **landed** (terminated): touching the ground on a landing cell no faster than ``landing_speed``;
    * **crash** (terminated, ``crash`` reward): touching an obstacle (``collision``), the ground outside a landing
      cell (``ground_contact``) or a landing cell too fast (``hard_landing``), or an empty battery in the air
      (``battery_empty``);
    * **no-fly zone** (terminated with the ``crash`` reward, only with ``nfz_terminates``): otherwise each entry
      into an NFZ cell is counted (``nfz_entries``) and costs the ``blocked`` reward;
    * **diverged** (truncated): a MuJoCo warning, a non-finite state, a speed or spin beyond the divergence
      limits, or leaving the world box; ``info["divergence"]`` says which, and the observation is the last sound
      one;
    * **max_steps** (truncated), as on the grid.

    ``info`` holds the task's episode metrics (:meth:`~hrgl_bench.envs.task.CoverageTask.read_metrics`), the
    flight's (``termination``, the reason above or "" while running; ``divergence``, ``nfz_entries``,
    ``flight_time``, ``energy``, ``action_time``) and, in discrete mode, ``action_mask``.

    ## Arguments

    ``config`` (:class:`~hrgl_bench.envs.config.TaskConfig`), ``quadrotor``
    (:class:`~hrgl_bench.envs.quadrotor.config.QuadrotorConfig`), ``render_mode`` (None or ``"rgb_array"``, the
    top camera), ``gmap`` (a map in place of the config's), and any TaskConfig or QuadrotorConfig field by
    keyword, e.g. ``gym.make("hrgl_bench/QuadrotorCoverage-Urban-v0", action_mode="waypoint")``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: TaskConfig | None = None, quadrotor: QuadrotorConfig | None = None,
                 render_mode: str | None = None, gmap: GridMap | None = None, **overrides: Any):
        check_render_mode(render_mode, self.metadata)
        task_overrides, quad_overrides = split_overrides(overrides)
        self.config = make_task_config(config, task_overrides)
        self.quadrotor = (quadrotor or QuadrotorConfig()).with_overrides(**quad_overrides)
        self.render_mode = render_mode
        self.task = QuadrotorCoverageTask(self.config, self.quadrotor, gmap=gmap, render=render_mode is not None)
        self.map = self.task.map
        self.observation_space = self.task.observation_space()
        self.action_space = self.task.action_space()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.seed(seed)
        self.task.reset(observe=False)
        return self.task.observe_one(0), self._info()

    def step(self, action):
        if self.task.done[0]:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        reward, terminated, truncated = self.task.step_one(action)
        return self.task.observe_one(0), reward, terminated, truncated, self._info()

    def _info(self) -> dict[str, Any]:
        info = self.task.metrics_of(0)
        if self.task.mode is ActionMode.DISCRETE:
            info["action_mask"] = self.action_masks()
        return info

    def action_masks(self) -> np.ndarray:
        """(A,) bool allowed discrete actions (the grid's rule; discrete action mode only)."""
        if self.task.mode is not ActionMode.DISCRETE:
            raise ValueError("action masks exist for the discrete action mode only")
        return self.task.action_masks()[0]

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.task.render()

    def close(self) -> None:
        self.task.close()
        super().close()
