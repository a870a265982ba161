"""One quadrotor coverage environment: :class:`QuadrotorCoverageTask`, the grid's task in continuous flight.

The map, the task parameters (:class:`~hrgl_bench.envs.config.TaskConfig`), the safety controller's move table,
the coverage bookkeeping, the observation builder and the episode state are the shared task base's
(:class:`~hrgl_bench.envs.task.CoverageTask`); only flight, sensing and the battery are new. The episode rules,
actions and rewards are documented on the gymnasium env
(:class:`~hrgl_bench.envs.quadrotor.env.QuadrotorCoverageEnv`), the battery units in
:mod:`~hrgl_bench.envs.quadrotor.energy`.

Sensing
-------
See :mod:`hrgl_bench.envs.quadrotor.sensing` for the footprint and line of sight. The camera covers what it sees
whenever the vehicle enters a cell (or the footprint's ring count changes with height), and at the end of every
action. As on the grid, nothing is seen before the first action: the camera switches on when the vehicle first
leaves its start cell or its first action ends, whichever is first. It is off during a LAND descent (a landing
step sees nothing on the grid).

Where the variants can differ: views from the points where the vehicle enters a cell (see the sensing module);
cells passed on a disturbed or timed-out flight; ``waypoint`` flights over any path, height and speed.

Hooks
-----
Disturbances plug in without touching the flight loop's code, through ``tick_hooks``, ``reset_hooks``,
``position_error`` and its rate ``position_error_rate``: :mod:`hrgl_bench.envs.quadrotor.disturbances` documents
them.

Speed
-----
The flight loop (controller, physics and the per-tick checks) runs compiled in
:mod:`~hrgl_bench.envs.quadrotor.flight`; Python sees only the ticks that raise an event.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from dm_control import mjcf

from hrgl_bench.envs.actions import check_discrete_action, check_route_action, check_waypoint_action
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.quadrotor import flight
from hrgl_bench.envs.quadrotor.action_flights import ActionFlights
from hrgl_bench.envs.quadrotor.avoidance import building_tops, pack_avoidance
from hrgl_bench.envs.quadrotor.config import (
    CRASHES,
    TERMINAL,
    ActionMode,
    Outcome,
    QuadrotorConfig,
    check_low_buildings,
)
from hrgl_bench.envs.quadrotor.controller import bind_follower
from hrgl_bench.envs.quadrotor.energy import EnduranceEstimate, EnergyModel, calibrate_flight, heading_of
from hrgl_bench.envs.quadrotor.faults import BAD_STATE_WARNINGS, contact_outcome, divergence_reason
from hrgl_bench.envs.quadrotor.routes import ROUTE_POINTS, vehicle_radius
from hrgl_bench.envs.quadrotor.scene import TopView, build_task_scene
from hrgl_bench.envs.quadrotor.sensing import CameraModel, CameraSensor
from hrgl_bench.envs.quadrotor.spaces import action_space, vehicle_space, world_box
from hrgl_bench.envs.task import CoverageTask, StepResult
from hrgl_bench.maps.gridmap import GridMap

VEHICLE_STATE_SIZE = 13

LANDING_HOP_SDS = 3.0
"""The centring hop before a precision landing that the return rule keeps, in standard deviations of the
navigation error per axis: the horizontal error exceeds 3 of them in 1.1% of fixes (a Rayleigh tail, exp(-4.5))."""
NEAR_GROUND = 1.0
"""Height above the resting height (m) below which the flight loop tracks the touchdown speed."""

TaskHook = Callable[["QuadrotorCoverageTask"], None]
"""A tick or reset hook (see the module docstring): called with the task."""


class QuadrotorCoverageTask(ActionFlights, CoverageTask):
    """One quadrotor coverage environment with the grid core's interface at ``num_envs = 1``.

    It satisfies :class:`~hrgl_bench.agents.base.GridState` (``config, map, num_envs, num_actions, pos,
    battery, coverage``) and mirrors :class:`~hrgl_bench.envs.grid.core.GridCore`'s ``reset / observe / step /
    step_one / metrics / metrics_of / done``, so the grid's policies and episode runner drive it unchanged.
    ``battery`` is a float number of grid action units (see :mod:`~hrgl_bench.envs.quadrotor.energy`).
    """

    battery_dtype = np.float64

    def __init__(self, config: TaskConfig, quadrotor: QuadrotorConfig | None = None, *, seed: int | None = None,
                 gmap: GridMap | None = None, render: bool = False):
        # The base's mask rule is the grid's, over the grid's action set, on the cell the vehicle is in and its
        # battery in grid action units: one implementation for both variants.
        super().__init__(config, 1, gmap)
        self.quad = quad = quadrotor or QuadrotorConfig()
        check_low_buildings(self.map, quad.altitude)
        self.mode = ActionMode(quad.action_mode)
        self.render_enabled = render
        self._build_flight(render)
        self._obs["vehicle"] = np.zeros((1, VEHICLE_STATE_SIZE), dtype=np.float32)
        self.nfz_entries = np.zeros(1, dtype=np.int32)
        self.outcome = Outcome.RUNNING
        self.divergence = ""
        self.energy_used = 0.0
        self.last_action_time = 0.0
        self._vehicle_state = np.zeros(VEHICLE_STATE_SIZE, dtype=np.float32)
        self.tick_hooks: list[TaskHook] = []
        self.reset_hooks: list[TaskHook] = []
        self.position_error = np.zeros(3)
        # Its rate, m/s (written by the hook that moves the error; the arrival test reads it), and the stated
        # accuracy of the estimate, m (one standard deviation per axis, as a receiver reports it; the return rule
        # reads it).
        self.position_error_rate = np.zeros(3)
        self.navigation_sd = 0.0
        self._nav_target = (0.0, 0.0, 0.0)
        self._nav_relative = True
        self._route_cells = 0
        self._route_cut = False
        self._route_cell: int | None = None
        self.seed(seed)

    # --- construction ---------------------------------------------------------------------------------

    def _build_flight(self, render: bool) -> None:
        """The scene, physics, follower, camera, energy model and the compiled flight loop's limits."""
        config, quad = self.config, self.quad
        self.scene = build_task_scene(self.map, quad.vehicle, quad.render_size, render,
                                      config.sensor_half_size if config.random_targets else None)
        self.frame = self.scene.frame
        self.physics = mjcf.Physics.from_mjcf_model(self.scene.root)
        self.model: mujoco.MjModel = self.physics.model.ptr
        self.data: mujoco.MjData = self.physics.data.ptr
        self._top_view = TopView(self.scene, self.model, quad.render_size)
        self.follower = bind_follower(self.model, self.data, quad.controller, self.scene.airframe_body,
                                      quad.control_period)
        self._bind_handles()
        self.camera = (CameraModel.matching_grid(self.map.cell_size, config.sensor_half_size, quad.altitude)
                       if quad.camera_fov is None else CameraModel.from_fov(self.map.cell_size, quad.camera_fov))
        self.sensor = CameraSensor(self.model, self.data, self.map, self.frame, self.camera,
                                   self.camera.rings(quad.ceiling), self._body,
                                   quad.corner_tolerance * self.map.cell_size)
        self.energy = EnergyModel.for_vehicle(quad.vehicle, quad.energy)
        self.calibration = calibrate_flight(quad, float(self.map.cell_size))
        self.endurance = EnduranceEstimate(float(self.map.cell_size), self.calibration)
        self._timing()
        self.world = world_box(self.frame, self.map, self.scene.params.margin_cells, self.quad.ceiling)
        self._set_loop_limits()

    def _bind_handles(self) -> None:
        model, data, binding = self.model, self.data, self.follower.binding
        self._body = binding.body_id
        self._qpos = data.qpos[binding.qpos_adr:binding.qpos_adr + 7]
        self._qvel = data.qvel[binding.qvel_adr:binding.qvel_adr + 6]
        self._xyz = data.qpos[binding.qpos_adr:binding.qpos_adr + 3]
        self._vehicle_geoms = frozenset(np.flatnonzero(model.geom_bodyid == self._body).tolist())
        self._ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
        self.vehicle_radius = vehicle_radius(model, self._body)
        """Horizontal radius of the airframe's collision shapes, m (what a route's legs keep from buildings)."""
        self.follower.set_avoidance(
            pack_avoidance(self.quad.avoidance, self.map, self.vehicle_radius, self.quad.controller.max_speed_xy,
                           self.quad.arrival_speed),
            building_tops(self.map, self.scene.params.min_obstacle_height))
        self._loop = flight.FlightLoop.bind(model, data, self.follower, self.quad.control_period, BAD_STATE_WARNINGS)

    def _timing(self) -> None:
        quad, cal = self.quad, self.calibration
        self.tick = quad.control_period * float(self.model.opt.timestep)
        self.hold_ticks = max(1, int(round(cal.step_period / self.tick)))
        self.timeout_ticks = max(1, int(math.ceil(quad.timeout_factor * cal.step_period / self.tick)))
        self.waypoint_ticks = max(1, int(math.ceil(quad.timeout_factor * cal.step_period
                                                   * max(1.0, quad.waypoint_reach) / self.tick)))
        self.unit_energy = cal.unit_energy
        self._rings_scale = self.camera.rings_scale()

    def _set_loop_limits(self) -> None:
        quad, tick = self.quad, self.tick
        self._loop.set_limits(
            self.world, self.frame, joules_per_tick=(self.energy.base_power * tick, self.energy.rotor_coef * tick),
            unit_energy=self.unit_energy, rings_scale=self._rings_scale, max_rings=self.sensor.max_rings,
            arrival=(quad.arrival_tolerance, quad.arrival_speed), near_ground=quad.vehicle.rest_height + NEAR_GROUND,
            tick_seconds=tick)

    # --- spaces ---------------------------------------------------------------------------------------

    def vehicle_space(self) -> gym.spaces.Box:
        return vehicle_space(self.world, self.quad)

    def observation_space(self) -> gym.spaces.Dict:
        spaces = dict(self.observer.shape.space().spaces)
        spaces["vehicle"] = self.vehicle_space()
        return gym.spaces.Dict(spaces)

    def action_space(self) -> gym.spaces.Space:
        return action_space(self.mode, self.frame, self.quad.ceiling, self.num_actions)

    # --- episodes -------------------------------------------------------------------------------------

    def reset(self, envs: np.ndarray | None = None, observe: bool = True) -> dict[str, np.ndarray] | None:
        """Start a new episode (``envs`` may only name env 0); returns the observation buffers if asked."""
        chosen = [0] if envs is None else np.asarray(envs).reshape(-1).tolist()
        if any(env != 0 for env in chosen):
            raise ValueError(f"a quadrotor task holds one env (0); cannot reset envs {chosen}")
        if not chosen:
            return self.observe() if observe else None
        self._begin_episodes(np.zeros(1, dtype=np.int64))
        self.nfz_entries[0] = 0
        self.outcome, self.divergence = Outcome.RUNNING, ""
        self.energy_used = self.last_action_time = 0.0
        self._loop.state[flight.F_ODOMETER] = 0.0
        self.position_error_rate[:] = 0.0
        self.endurance.reset()
        self._place_vehicle(*self.map.cell_of(int(self.pos[0])))
        for hook in self.reset_hooks:
            hook(self)
        self._sense_position()
        return self.observe() if observe else None

    def refresh_model_constants(self) -> None:
        """The model's derived constants (subtree masses, solver weights) again, after a disturbance changed it."""
        mujoco.mj_setConst(self.model, mujoco.MjData(self.model))

    def _place_vehicle(self, row: int, col: int) -> None:
        mujoco.mj_resetData(self.model, self.data)
        x, y = self.frame.cell_to_xy(row, col)
        self._qpos[:] = (x, y, self.quad.altitude, 1.0, 0.0, 0.0, 0.0)
        self._qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.follower.reset()
        self._nav_target, self._nav_relative = tuple(self._xyz.tolist()), True
        self._start_cell = self._cell = (row, col)
        self._rings = self._rings_at(self.quad.altitude)
        self._armed = self._landing = self._in_nfz = False
        self._step_reward = 0.0
        self._vehicle_state = self._read_vehicle_state()

    def observe(self) -> dict[str, np.ndarray]:
        self.observer.build(self._obs, self.pos, self.coverage, self.battery)
        self._obs["vehicle"][0] = self._vehicle_state
        return self._obs

    def observe_one(self, env: int = 0) -> dict[str, np.ndarray]:
        obs = super().observe_one(env)
        obs["vehicle"] = self._vehicle_state.copy()
        return obs

    # --- actions --------------------------------------------------------------------------------------

    def budget(self) -> np.ndarray:
        """(1,) whole grid moves the task still allows: the return rule's budget.

        The least of three: the grid's budget (the battery the episode started with, in grid actions, less the
        steps taken), the steps left before ``max_steps``, and the moves the energy left affords. The last prices a
        move at the energy per metre and per second measured on the flight so far
        (:class:`~hrgl_bench.envs.quadrotor.energy.EnduranceEstimate`) and keeps in reserve, for the moves home from
        here (the flight to the nearest landing cell and the landing), ``return_reserve`` times their excess cost,
        ``return_spread`` deviations of a move's cost and the dearest move seen. So the energy actually spent can
        only shorten the grid's budget: a vehicle that spends more per move than the nominal one (wind, a
        heavier airframe, weaker rotors) turns home sooner, and one that flies cheaper moves (routes) flies the
        grid's episode and lands with energy to spare. The action masks, the planners and the hierarchy's subgoal
        and return decisions all read it. With precision landing, the moves home also hold the hop that centres
        the vehicle over the pad before it descends: three times the navigation's stated accuracy
        (``navigation_sd``, the receiver's reported standard deviation; 0 without position noise), in cells.
        """
        # The hop is flown on top of the moves the masks count: kept whole, at a move home's price.
        hop = self._landing_hop()
        home = float(self.masker.home_dist[int(self.pos[0])]) + 1.0 + hop
        moves = self.endurance.moves_left(float(self.battery[0]) * self.unit_energy, home, self.quad.return_reserve,
                                          self.quad.return_spread) - hop
        grid = np.minimum(self.start_battery - self.steps, self.max_steps - self.steps)
        return np.minimum(np.floor(np.array([max(moves, 0.0)])), grid)

    def _landing_hop(self) -> float:
        """Cells of the centring hop a precision landing may fly (see :meth:`budget`)."""
        if not self.quad.precision_landing:
            return 0.0
        return LANDING_HOP_SDS * self.navigation_sd / float(self.map.cell_size)

    @property
    def distance_flown(self) -> float:
        """Horizontal distance flown this episode, m (the flight loop's odometer)."""
        return float(self._loop.state[flight.F_ODOMETER])

    @property
    def sensor_footprint(self) -> tuple[float, float, float]:
        """The camera's ground footprint as the coverage counts it now: the world (x, y) of the centre of the cell
        below the vehicle and the half-width of its ``(2 rings + 1)^2`` square of cells, m (for drawing it)."""
        row, col = self._cell
        x, y = self.frame.cell_to_xy(row, col)
        return x, y, (self._rings + 0.5) * self.frame.cell_size

    def action_masks(self) -> np.ndarray:
        """(1, A) bool: the grid's allowed discrete actions now (:mod:`hrgl_bench.envs.masks`)."""
        return self.masker(self.pos, self.budget())

    def check_action(self, action) -> int | np.ndarray:
        """The action as an int (discrete), a float64 (3,) array (waypoint) or a float64 (ROUTE_POINTS, 4) array
        (route); ValueError if it is not one."""
        if self.mode is ActionMode.WAYPOINT:
            return check_waypoint_action(action)
        if self.mode is ActionMode.ROUTE:
            return check_route_action(action, ROUTE_POINTS)
        return check_discrete_action(action, self.num_actions)

    def step(self, actions, active: np.ndarray | None = None, *, checked: bool = False) -> StepResult:
        """:meth:`GridCore.step` for the one env: ``actions`` is shape (1,) (discrete), (1, 3) (waypoint) or
        (1, ROUTE_POINTS, 4) (route).

        ``checked`` is accepted for the grid core's signature; flight actions are always validated (it is
        cheap next to the flight).
        """
        live = True if active is None else bool(np.asarray(active).reshape(-1)[0])
        if not live:
            zero = np.zeros(1, dtype=bool)
            return StepResult(np.zeros(1), zero, zero.copy(), np.zeros(1, dtype=np.int32), zero.copy())
        action = np.asarray(actions)
        if self.mode is ActionMode.DISCRETE:
            action = action.reshape(())
        elif self.mode is ActionMode.WAYPOINT:
            action = action.reshape(3)
        before = int(self.coverage.covered[0])
        refused_before = int(self.safety_activations[0])
        reward, terminated, truncated = self.step_one(action)
        return StepResult(np.array([reward]), np.array([terminated]), np.array([truncated]),
                          np.array([int(self.coverage.covered[0]) - before], dtype=np.int32),
                          np.array([int(self.safety_activations[0]) > refused_before]))

    def step_one(self, action) -> tuple[float, bool, bool]:
        """Fly one action; returns (reward, terminated, truncated) like :meth:`GridCore.step_one`."""
        if self.done[0]:
            raise RuntimeError("the episode has ended; call reset first")
        action = self.check_action(action)
        self.steps[0] += 1
        self._step_reward = 0.0
        time_before, energy_before, metres_before = float(self.data.time), self.energy_used, self.distance_flown
        x_before, y_before = self._xyz[0], self._xyz[1]
        refused = False
        outcome = self._check_state()
        if outcome is None:
            if self.mode is ActionMode.WAYPOINT:
                outcome = self._fly_waypoint(action)
            elif self.mode is ActionMode.ROUTE:
                outcome, refused = self._fly_route(action)
            else:
                outcome, refused = self._fly_discrete(action)
        if outcome is None:
            outcome = self._finish_action()
        if outcome is not Outcome.DIVERGED:
            self._sense_position()
        self.last_action_time = float(self.data.time) - time_before if outcome is not Outcome.DIVERGED else 0.0
        if outcome is not Outcome.DIVERGED:
            self.endurance.record(max(self.distance_flown - metres_before, 0.0), self.last_action_time,
                                  max(self.energy_used - energy_before, 0.0),
                                  heading_of(self._xyz[0] - x_before, self._xyz[1] - y_before))
        return self._settle(outcome, refused)

    # --- the flight loop (the hot path) ---------------------------------------------------------------

    def _fly(self, max_ticks: int, arrive: bool) -> Outcome | None:
        """Run the controller and physics for up to ``max_ticks`` control ticks; None when the flight ended
        normally (arrival or the tick limit), else the outcome that ended the episode."""
        battery, used = float(self.battery[0]), self.energy_used
        try:
            battery, used, outcome = self._ticks(max_ticks, arrive, battery, used)
        finally:
            self.battery[0], self.energy_used = max(battery, 0.0), used
        return outcome

    def _ticks(self, max_ticks: int, arrive: bool, battery: float,
               used: float) -> tuple[float, float, Outcome | None]:
        # The ticks run compiled (flight.fly_ticks); Python sees only the ticks that raise an event, and every
        # tick when hooks must run between ticks.
        loop, hooks = self._loop, self.tick_hooks
        state = loop.state
        (row, col), rings = self._cell, self._rings
        state[flight.F_BATTERY], state[flight.F_USED] = battery, used
        state[flight.F_ROW], state[flight.F_COL], state[flight.F_RINGS] = row, col, rings
        state[flight.F_APPROACH] = math.hypot(*self._qvel[:3].tolist())
        left = max_ticks
        while left > 0:
            if hooks:
                for hook in hooks:
                    hook(self)
                self._send_target()
                # A target the vehicle sees directly (a pad) does not drift with the estimate.
                drift = self.position_error_rate[:2].tolist() if self._nav_relative else (0.0, 0.0)
                state[flight.F_DRIFT_X], state[flight.F_DRIFT_Y] = drift
            ticks, events = loop.run(1 if hooks else left, arrive)
            left -= ticks
            if hooks:
                self._count_route_cell()
            if events:
                outcome, stop = self._tick_events(events)
                if stop:
                    return float(state[flight.F_BATTERY]), float(state[flight.F_USED]), outcome
        return float(state[flight.F_BATTERY]), float(state[flight.F_USED]), None

    def _tick_events(self, events: int) -> tuple[Outcome | None, bool]:
        """Handle the events of one tick, in :mod:`~hrgl_bench.envs.quadrotor.flight`'s order; returns the
        outcome and whether the flight stops (an episode end, or arrival)."""
        state = self._loop.state
        if events & flight.EV_DIVERGED:
            return self._diverged(self._divergence_reason()), True
        if events & flight.EV_CONTACT:
            outcome = contact_outcome(self.data.contact.geom[:self.data.ncon].tolist(), self._vehicle_geoms,
                                      self._ground, float(state[flight.F_CONTACT_APPROACH]), self._cell, self.map,
                                      self.quad.landing_speed)
            if outcome is not None:
                return outcome, True
        if events & flight.EV_VIEW:
            x, y, z = self._xyz.tolist()
            cell = (int(state[flight.F_ROW]), int(state[flight.F_COL]))
            outcome = self._enter(cell, int(state[flight.F_RINGS]), x, y, z)
            if outcome is not None:
                return outcome, True
            if self._route_cut:
                return None, True
        if events & flight.EV_BATTERY:
            return Outcome.BATTERY, True
        return None, bool(events & flight.EV_ARRIVED)

    def _enter(self, cell: tuple[int, int], rings: int, x: float, y: float, z: float) -> Outcome | None:
        """The view changed: a new cell (NFZ bookkeeping, position) and/or a new footprint size."""
        moved = cell != self._cell
        self._cell, self._rings = cell, rings
        if moved:
            self._count_route_cell()
            row, col = cell
            h, w = self.map.shape
            inside = 0 <= row < h and 0 <= col < w
            self.pos[0] = self._clamped_cell(row, col)
            if cell != self._start_cell:
                self._armed = True
            if inside and self.map.nfz[row, col] and not self._in_nfz:
                self.nfz_entries[0] += 1
                self._step_reward += self.config.reward.blocked
                if self.quad.nfz_terminates:
                    self._in_nfz = True
                    return Outcome.NFZ
            self._in_nfz = inside and bool(self.map.nfz[row, col])
        self._sense(x, y, z)
        return None

    def _count_route_cell(self) -> None:
        """A route's step count: one per cell the navigation estimate enters (checked at every true cell change,
        and at every tick while hooks move the estimate); the route stops once the steps reach ``max_steps``."""
        if self.mode is not ActionMode.ROUTE:
            return
        cell = self._estimated_cell()
        if cell is None or cell == self._route_cell:
            return
        self._route_cell = cell
        self._route_cells += 1
        if int(self.steps[0]) + self._route_cells - 1 >= self.max_steps:
            self._route_cut = True

    def _sense(self, x: float, y: float, z: float) -> None:
        if not self._armed or self._landing:
            return
        row, col = self._cell
        newly = self.sensor.cover(self.coverage, np.array((x, y, z)), row, col, self._rings, int(self.steps[0]))
        self._step_reward += self.config.reward.coverage * newly

    def _finish_action(self) -> Outcome | None:
        """After a flight that did not end the episode: check the state, switch the camera on, take a view."""
        outcome = self._check_state()
        if outcome is not None:
            return outcome
        self._armed = True
        x, y, z = self._xyz.tolist()
        self._sense(x, y, z)
        return None

    # --- faults ---------------------------------------------------------------------------------------

    def _check_state(self) -> Outcome | None:
        reason = self._divergence_reason()
        return None if not reason else self._diverged(reason)

    def _divergence_reason(self) -> str:
        return divergence_reason(self._loop.warning_counts, self._qpos, self._qvel, self.quad, self.world)

    def _diverged(self, reason: str) -> Outcome:
        self.divergence = reason
        return Outcome.DIVERGED

    def _read_vehicle_state(self) -> np.ndarray:
        return np.concatenate([self._qpos, self._qvel]).astype(np.float32)

    # --- rewards and bookkeeping ----------------------------------------------------------------------

    def _settle(self, outcome: Outcome | None, refused: bool) -> tuple[float, bool, bool]:
        rewards = self.config.reward
        reward = self._step_reward
        outcome = outcome or Outcome.RUNNING
        if outcome is Outcome.LANDED:
            self.landed[0] = True
        else:
            reward += rewards.step
        if refused:
            reward += rewards.blocked
            self.safety_activations[0] += 1
        if outcome in CRASHES:
            self.crashed[0] = True
        if outcome in CRASHES or outcome is Outcome.NFZ:
            reward += rewards.crash
        terminated = outcome in TERMINAL
        truncated = outcome is Outcome.DIVERGED
        if not terminated and not truncated and int(self.steps[0]) >= self.max_steps:
            truncated, outcome = True, Outcome.MAX_STEPS
        # The vehicle key keeps the last sound state, so no observation ever holds NaN or leaves its space.
        if outcome is not Outcome.DIVERGED and not self._divergence_reason():
            self._vehicle_state = self._read_vehicle_state()
        self.outcome = outcome
        self.return_reward[0] += reward
        self.done[0] = terminated or truncated
        return reward, terminated, truncated

    def metrics(self) -> dict[str, np.ndarray]:
        """:meth:`CoverageTask.metrics` plus the flight's numeric ones (arrays of shape (1,))."""
        out = super().metrics()
        out.update({key: np.array([value]) for key, value in self._flight_metrics().items()
                    if not isinstance(value, str)})
        return out

    def metrics_of(self, env: int = 0) -> dict[str, Any]:
        """The task's per-episode metrics (:meth:`CoverageTask.read_metrics`) plus the flight's."""
        out: dict[str, Any] = super().metrics_of(env)
        out.update(self._flight_metrics())
        return out

    def _flight_metrics(self) -> dict[str, Any]:
        """termination, divergence, nfz_entries, flight_time (s), energy (J), action_time (s of the last action),
        distance (m flown horizontally) and covered_targets (the count behind ``coverage``, for energy per cell)."""
        return {"termination": self.outcome.value, "divergence": self.divergence,
                "nfz_entries": int(self.nfz_entries[0]), "flight_time": float(self.data.time),
                "energy": float(self.energy_used), "action_time": float(self.last_action_time),
                "distance": self.distance_flown, "covered_targets": int(self.coverage.covered[0])}

    def estimated_position(self) -> np.ndarray:
        """The navigation estimate of the vehicle's position (world m): the truth plus ``position_error``. What a
        policy flying ``waypoint`` offsets should aim from (the offsets are taken from it)."""
        return self._xyz + self.position_error

    # --- rendering ------------------------------------------------------------------------------------

    def render(self) -> np.ndarray:
        """The top camera's view, ``render_size`` (height, width, 3) uint8, targets coloured by coverage."""
        if not self.render_enabled:
            raise RuntimeError("this task was built without render=True: its scene has no target geoms")
        return self._top_view.render(self.data, self.coverage.target_map(0), self.coverage.uncovered_map(0))

    def close(self) -> None:
        self._top_view.close()

    def _rings_at(self, height: float) -> int:
        return min(max(self.camera.rings(height), 0), self.sensor.max_rings)
