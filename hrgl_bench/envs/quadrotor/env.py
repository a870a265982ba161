"""The coverage task flown by the MuJoCo quadrotor: :class:`QuadrotorCoverageTask` and its gymnasium env.

The grid's task (:mod:`hrgl_bench.envs.grid.core`) in continuous flight. The map, the task parameters
(:class:`~hrgl_bench.envs.config.TaskConfig`), the safety controller's move table, the coverage bookkeeping and
the observation builder are the grid's own objects; only flight, sensing and the battery are new.

Episode
-------
The vehicle starts hovering at the nominal altitude over a landing cell drawn like the grid's start, with a
battery drawn from ``battery_range`` (the same draws, in the same order, as the grid core: one seed gives both
variants the same start, battery and targets). It ends:

* **landed** (terminated): touching the ground on a landing cell no faster than ``landing_speed``;
* **crash** (terminated, ``crash`` reward): touching an obstacle (``collision``), the ground outside a landing
  cell (``ground_contact``) or a landing cell too fast (``hard_landing``), or an empty battery in the air
  (``battery_empty``);
* **no-fly zone** (terminated with the ``crash`` reward, only with ``nfz_terminates``): otherwise each entry
  into an NFZ cell is counted (``nfz_entries``) and costs the ``blocked`` reward;
* **diverged** (truncated): a MuJoCo warning, a non-finite state, a speed or spin beyond the divergence limits,
  or leaving the world box; ``info["divergence"]`` says which, and the observation is the last sound one;
* **max_steps** (truncated), as on the grid.

``info["termination"]`` names the reason ("" while running).

Actions
-------
``discrete`` (the grid's actions): each action moves the waypoint one cell from the cell the vehicle is in
(the grid's move table, so moves into obstacles, NFZs or off the map are refused as safety activations), hovers,
or lands (refused off a landing cell). A move flies to the new cell's centre at the nominal altitude and ends
on arrival (``arrival_tolerance``, ``arrival_speed``) or after ``timeout_factor`` step periods. HOVER and
refused actions hold the cell's centre for one step period. LAND descends onto the pad. The step period is
the time of a reference one-cell move (see the energy model).

``waypoint``: a ``Box(-1, 1, (3,))`` action is an offset from the vehicle's position, scaled by
``waypoint_reach`` cells horizontally and ``waypoint_climb`` metres vertically; the target is clamped to the
map's cell centres and to heights ``[0, max_altitude]`` (0 descends to the ground: a landing on a pad, a crash
elsewhere). No safety controller: collisions are possible. The step ends on arrival or after
``timeout_factor * max(1, waypoint_reach)`` step periods.

Out-of-range, NaN or infinite actions raise ``ValueError``.

Rewards are the grid's (:class:`~hrgl_bench.envs.config.RewardConfig`): ``coverage`` per newly covered target,
``step`` per action that does not end landed, ``blocked`` per refused action and per NFZ entry, ``crash`` on a
crash.

Energy model and battery units
------------------------------
Electrical power is ``P = avionics_power + sum_i f_i^1.5 / (FoM * eta * sqrt(2 rho A))`` for rotor thrusts
``f_i``: momentum theory's ideal induced power per rotor of disc area ``A`` (the prop radius), divided by a
rotor figure of merit and the motor/ESC efficiency; the avionics term is the cost of flight time itself. The
default 1.25 kg vehicle hovers at about 140 W.

The battery is counted in *grid action units*, so its observation channel (battery / the range's maximum) means
what it means on the grid. One unit is calibrated once per configuration (:func:`calibrate_flight`) by flying
the reference actions in an empty world: the largest of the energies of a one-cell move (hover to hover, until
arrival), a hover for that move's duration (the *step period*) and a landing from the nominal altitude. So no
reference action costs more than one unit (a hover about 0.92, a landing about 0.7 with the defaults); a move
that starts with speed left from the last one (within the arrival tolerance) can cost up to about 1 % more,
which the cheaper hovers and landings more than repay, so a budget that a grid planner keeps in actions is not
overdrawn by normal flight. ``battery`` is the float number of units left.

Sensing
-------
See :mod:`hrgl_bench.envs.quadrotor.sensing` for the footprint and line of sight. The camera covers what it sees
whenever the vehicle enters a cell (or the footprint's ring count changes with height), and at the end of every
action. As on the grid, nothing is seen before the first action: the camera switches on when the vehicle first
leaves its start cell or its first action ends, whichever is first. It is off during a LAND descent (a landing
step sees nothing on the grid).

Where the variants can differ: views from the points where the vehicle enters a cell (see the sensing module);
cells passed on a disturbed or timed-out flight; ``waypoint`` flights over any path, height and speed.

Observation
-----------
The grid's ``local``, ``global``, ``battery`` and ``position`` (identical keys, shapes and dtypes, built by the
same :class:`~hrgl_bench.envs.observation.ObservationBuilder` from the vehicle's cell), plus ``vehicle``:
float32 (13,), the free joint's position (3, world m), orientation quaternion (4, w x y z), linear velocity
(3, world m/s) and angular velocity (3, body rad/s).

Hooks
-----
Disturbances (wind, model errors, sensor noise; see :mod:`hrgl_bench.envs.quadrotor.disturbances`) plug in
without touching the flight loop's code:

* ``tick_hooks``: callables ``hook(task)`` run once per control tick, before the controller computes the rotor
  thrusts (e.g. to write an external force into ``data.xfrc_applied``, or to move ``position_error``);
* ``reset_hooks``: callables ``hook(task)`` run at every reset, after the vehicle is placed;
* ``position_error`` (3,) m, zero by default: the error of the navigation position estimate (estimate = truth +
  error; hooks write it in place). The waypoint follower, the arrival test, ``waypoint`` offsets and the cell
  the agent observes (``pos``, and so the discrete move table) use the estimate; contacts, the camera, NFZ
  entries, landing pads and the ``vehicle`` observation key use the truth. The follower gets the estimate by
  being given the target shifted by ``-error`` (its position loop is then exactly that of a controller reading
  the estimate; velocities stay true).

With no hooks and a zero error the flight is exactly the unhooked one.

Speed
-----
The flight controller runs once every ``control_period`` physics steps (a zero-order hold on the rotor thrusts
between updates, with its integrator and heading ramp told the true period). Controller, physics and the
per-tick checks (MuJoCo's bad-state warnings, the world box, energy, the airframe's contact sensor, the cell and
footprint under the vehicle, battery, arrival) run compiled in :mod:`~hrgl_bench.envs.quadrotor.flight`, which
calls MuJoCo's C ``mj_step`` directly; Python sees only the ticks that raise an event (a new cell or footprint
size, a contact, an empty battery, arrival, divergence), or every tick while tick hooks are installed. Rays are
cast only when the view changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from enum import StrEnum
from functools import lru_cache
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from dm_control import mjcf

from hrgl_bench.envs.actions import check_discrete_action
from hrgl_bench.envs.config import Action, TaskConfig
from hrgl_bench.envs.coverage import CoverageTracker
from hrgl_bench.envs.episodes import EpisodeStarts
from hrgl_bench.envs.grid.core import StepResult, build_move_tables, load_core_map, milestone_key, task_masker
from hrgl_bench.envs.grid.env import make_task_config
from hrgl_bench.envs.observation import ObservationBuilder, layout_for
from hrgl_bench.envs.quadrotor import flight
from hrgl_bench.envs.quadrotor.controller import ControllerParams, WaypointFollower
from hrgl_bench.envs.quadrotor.scene import SceneModel, SceneParams, build_scene, set_geom_rgba
from hrgl_bench.envs.quadrotor.sensing import CameraModel, CameraSensor
from hrgl_bench.envs.quadrotor.vehicle import AIRFRAME_BODY, VehicleParams, load_vehicle_mjcf
from hrgl_bench.maps.generator import target_eligible_cells
from hrgl_bench.maps.gridmap import GridMap, MapError

VEHICLE_STATE_SIZE = 13
# MuJoCo's bad-value warnings, checked every control tick: on each it resets the data (or zeroes a bad ctrl),
# so a diverged state would otherwise reappear as a vehicle standing on the start pad. All warnings are checked
# at the start and end of every action.
BAD_STATE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                      mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL)
NEAR_GROUND = 1.0
"""Height above the resting height (m) below which the flight loop tracks the touchdown speed."""
ALL_WARNINGS = tuple(w for name, w in mujoco.mjtWarning.__members__.items() if name.startswith("mjWARN_"))
# The simulated seconds a calibration flight may take before the configuration is declared unflyable.
CALIBRATION_LIMIT_S = 60.0

TaskHook = Callable[["QuadrotorCoverageTask"], None]
"""A tick or reset hook (see the module docstring): called with the task."""


class ActionMode(StrEnum):
    DISCRETE = "discrete"
    WAYPOINT = "waypoint"


class Outcome(StrEnum):
    """Why an episode ended (``info["termination"]``); ``RUNNING`` while it has not."""

    RUNNING = ""
    LANDED = "landed"
    BATTERY = "battery_empty"
    COLLISION = "collision"
    GROUND = "ground_contact"
    HARD_LANDING = "hard_landing"
    NFZ = "nfz"
    DIVERGED = "diverged"
    MAX_STEPS = "max_steps"


CRASHES = frozenset({Outcome.BATTERY, Outcome.COLLISION, Outcome.GROUND, Outcome.HARD_LANDING})
TERMINAL = CRASHES | {Outcome.LANDED, Outcome.NFZ}


@dataclass(frozen=True)
class EnergyParams:
    """Electrical power model (see the module docstring).

    Attributes:
        figure_of_merit: ideal induced power over actual rotor power in hover (0.6-0.75 for small props).
        drive_efficiency: electrical-to-shaft efficiency of motor and ESC.
        avionics_power: flight computer, radio and camera, W; drawn for every second of flight.
    """

    figure_of_merit: float = 0.65
    drive_efficiency: float = 0.85
    avionics_power: float = 15.0

    def __post_init__(self) -> None:
        if not (0 < self.figure_of_merit <= 1 and 0 < self.drive_efficiency <= 1 and self.avionics_power >= 0):
            raise ValueError(f"EnergyParams need 0 < figure_of_merit, drive_efficiency <= 1 and avionics_power >= 0,"
                             f" got {self}")


@dataclass(frozen=True)
class EnergyModel:
    """``power(f) = base_power + rotor_coef * sum(f_i ** 1.5)``, W, for rotor thrusts ``f`` in N."""

    base_power: float
    rotor_coef: float

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams, params: EnergyParams) -> EnergyModel:
        if vehicle.air_density <= 0:
            raise ValueError("the rotor power model needs an air density > 0")
        disc = math.pi * vehicle.prop_radius ** 2
        coef = 1.0 / (params.figure_of_merit * params.drive_efficiency * math.sqrt(2.0 * vehicle.air_density * disc))
        return cls(params.avionics_power, coef)

    def power(self, thrusts: tuple[float, ...]) -> float:
        return self.base_power + self.rotor_coef * sum(f * math.sqrt(f) for f in thrusts if f > 0)

    def hover_power(self, vehicle: VehicleParams) -> float:
        return self.power((vehicle.hover_thrust,) * 4)


@dataclass(frozen=True)
class QuadrotorConfig:
    """Everything about the quadrotor variant that the grid's :class:`TaskConfig` does not hold.

    Attributes:
        action_mode: ``"discrete"`` (the grid's actions) or ``"waypoint"`` (continuous targets).
        altitude: nominal flight height of the vehicle's centre above the ground, m. Below the lowest roof of
            every shipped map, so buildings block sight as on the grid.
        camera_fov: full field of view of the square nadir camera, degrees; None chooses the one whose
            footprint at ``altitude`` is the grid's ``(2r+1)^2`` square.
        corner_tolerance: how far (as a fraction of a cell) a sight line may cut past a building's corner
            without being blocked: the grid's "touching a corner does not block", robust to hover wobble.
        control_period: physics steps per flight-controller update (1 = every step).
        arrival_tolerance, arrival_speed: a move has arrived within this distance (m) and below this speed (m/s).
        timeout_factor: a move (or landing) ends after this many step periods even if it has not arrived.
        landing_speed: the fastest touchdown on a landing cell that counts as a landing, m/s.
        landing_depth: how far below its resting height the descent aims, m, so it settles on its skids.
        waypoint_reach: ``waypoint`` mode's horizontal reach per unit action, cells.
        waypoint_climb: its vertical reach per unit action, m; None means ``altitude``.
        max_altitude: highest waypoint, m; None means twice ``altitude``.
        nfz_terminates: end the episode at the first NFZ entry.
        divergence_speed, divergence_rate: speed (m/s) and body rate (rad/s) beyond which the simulation
            counts as diverged.
        render_size: (height, width) of ``render()`` frames, pixels.
        vehicle, controller, energy: the airframe, its flight controller and the power model.
    """

    action_mode: str = ActionMode.DISCRETE.value
    altitude: float = 4.0
    camera_fov: float | None = None
    corner_tolerance: float = 0.03
    control_period: int = 4
    arrival_tolerance: float = 0.25
    arrival_speed: float = 0.25
    timeout_factor: float = 3.0
    landing_speed: float = 1.0
    landing_depth: float = 0.05
    waypoint_reach: float = 2.0
    waypoint_climb: float | None = None
    max_altitude: float | None = None
    nfz_terminates: bool = False
    divergence_speed: float = 50.0
    divergence_rate: float = 100.0
    render_size: tuple[int, int] = (480, 640)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    energy: EnergyParams = field(default_factory=EnergyParams)

    def __post_init__(self) -> None:
        ActionMode(self.action_mode)
        positive = ("altitude", "arrival_tolerance", "arrival_speed", "timeout_factor", "landing_speed",
                    "waypoint_reach", "divergence_speed", "divergence_rate")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"QuadrotorConfig.{name} must be positive, got {getattr(self, name)}")
        if self.control_period < 1 or self.corner_tolerance < 0 or self.landing_depth < 0:
            raise ValueError("control_period must be >= 1 and corner_tolerance, landing_depth >= 0")
        if self.camera_fov is not None and not 0 < self.camera_fov < 180:
            raise ValueError(f"camera_fov must lie in (0, 180) degrees, got {self.camera_fov}")
        if self.max_altitude is not None and self.max_altitude < self.altitude:
            raise ValueError(f"max_altitude {self.max_altitude} is below the nominal altitude {self.altitude}")
        if self.waypoint_climb is not None and self.waypoint_climb <= 0:
            raise ValueError(f"waypoint_climb must be positive, got {self.waypoint_climb}")
        if min(self.render_size) < 1:
            raise ValueError(f"render_size must be positive, got {self.render_size}")

    @property
    def ceiling(self) -> float:
        return self.max_altitude if self.max_altitude is not None else 2.0 * self.altitude

    @property
    def climb(self) -> float:
        return self.waypoint_climb if self.waypoint_climb is not None else self.altitude

    def with_overrides(self, **overrides) -> QuadrotorConfig:
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise TypeError(f"unknown quadrotor parameter(s) {unknown}; valid: {sorted(known)}")
        return replace(self, **overrides)


# Headroom between a low building's roof and the vehicle's centre at the nominal altitude, m: more than the
# airframe's half-height plus the controller's altitude wobble.
LOW_BUILDING_CLEARANCE = 1.0


def check_low_buildings(gmap: GridMap, altitude: float) -> None:
    """Low buildings are flown over, so each roof must stay :data:`LOW_BUILDING_CLEARANCE` below ``altitude``."""
    if not gmap.low.any():
        return
    tallest = float(gmap.heights[gmap.low].max())
    if tallest > altitude - LOW_BUILDING_CLEARANCE:
        r, c = map(int, np.argwhere(gmap.low & (gmap.heights == tallest))[0])
        raise MapError(gmap.source, f"a low building {tallest:g} m tall cannot be flown over at the nominal "
                       f"altitude {altitude:g} m (it needs {LOW_BUILDING_CLEARANCE:g} m of clearance): lower it "
                       "(low_building_height) or raise QuadrotorConfig.altitude", row=r, col=c)


def split_overrides(overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Keyword arguments split into TaskConfig fields and QuadrotorConfig fields (unknown names go to the
    TaskConfig side, whose error lists the valid ones)."""
    quad_names = {f.name for f in fields(QuadrotorConfig)}
    task = {k: v for k, v in overrides.items() if k not in quad_names}
    quad = {k: v for k, v in overrides.items() if k in quad_names}
    if isinstance(quad.get("render_size"), list):
        quad["render_size"] = tuple(quad["render_size"])
    return task, quad


def bind_follower(model: mujoco.MjModel, data: mujoco.MjData, params: ControllerParams, body: str,
                  control_period: int) -> WaypointFollower:
    """A :class:`WaypointFollower` to be stepped once every ``control_period`` physics steps.

    The follower reads its sample period from the model's timestep when it binds (its velocity integrator and
    heading ramp integrate over it), so the model shows the control period for that moment only.
    """
    physics_dt = float(model.opt.timestep)
    model.opt.timestep = physics_dt * control_period
    try:
        return WaypointFollower(model, data, params, body)
    finally:
        model.opt.timestep = physics_dt


@dataclass(frozen=True)
class FlightCalibration:
    """The reference actions of :func:`calibrate_flight`: durations (s) and energies (J)."""

    step_period: float
    move_energy: float
    hover_energy: float
    land_time: float
    land_energy: float

    @property
    def unit_energy(self) -> float:
        """One battery unit, J: the costliest reference action."""
        return max(self.move_energy, self.hover_energy, self.land_energy)


@lru_cache(maxsize=32)
def calibrate_flight(quad: QuadrotorConfig, cell_size: float) -> FlightCalibration:
    """Fly the reference actions in an empty world with a ground plane, under the env's controller settings.

    From a hover at ``quad.altitude``: a one-cell move along +x until arrival (its time is the step period),
    a hover of one step period, and a descent until the skids touch the ground.
    """
    root = load_vehicle_mjcf(quad.vehicle)
    root.worldbody.add("geom", name="calibration_ground", type="plane", size=[4 * cell_size, 4 * cell_size, 1])
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    data = mujoco.MjData(model)
    energy = EnergyModel.for_vehicle(quad.vehicle, quad.energy)
    follower = _hovering_follower(model, data, quad)
    start = follower.position
    follower.set_target(start + [cell_size, 0.0, 0.0])
    period, move_energy = _calibration_leg(model, data, follower, quad, energy, "arrive", 0.0)
    _, hover_energy = _calibration_leg(model, data, follower, quad, energy, "hold", period)
    follower.set_target([start[0] + cell_size, start[1], quad.vehicle.rest_height - quad.landing_depth])
    land_time, land_energy = _calibration_leg(model, data, follower, quad, energy, "touch", 0.0)
    return FlightCalibration(period, move_energy, hover_energy, land_time, land_energy)


def _hovering_follower(model: mujoco.MjModel, data: mujoco.MjData, quad: QuadrotorConfig) -> WaypointFollower:
    mujoco.mj_resetData(model, data)
    data.qpos[2] = quad.altitude
    mujoco.mj_forward(model, data)
    return bind_follower(model, data, quad.controller, AIRFRAME_BODY, quad.control_period)


def _calibration_leg(model: mujoco.MjModel, data: mujoco.MjData, follower: WaypointFollower,
                     quad: QuadrotorConfig, energy: EnergyModel, until: str, hold: float) -> tuple[float, float]:
    """Fly until arrival (``"arrive"``), for ``hold`` seconds (``"hold"``) or until a contact (``"touch"``);
    returns the time taken and the energy used."""
    tick = quad.control_period * float(model.opt.timestep)
    joules, ticks = 0.0, 0
    limit = int(math.ceil((hold if until == "hold" else CALIBRATION_LIMIT_S) / tick))
    while ticks < limit:
        joules += energy.power(follower.step()) * tick
        mujoco.mj_step(model, data, quad.control_period)
        ticks += 1
        if until == "arrive" and follower.arrived(quad.arrival_tolerance, quad.arrival_speed):
            break
        if until == "touch" and data.ncon:
            break
    else:
        if until != "hold":
            raise RuntimeError(f"calibration flight '{until}' did not finish in {CALIBRATION_LIMIT_S} s: the "
                               "controller cannot fly this configuration")
    return ticks * tick, joules


@dataclass(frozen=True)
class WorldBox:
    """The region the vehicle may be in before the simulation counts as diverged (the ground's extent)."""

    x: float
    y: float
    z_low: float
    z_high: float


class QuadrotorCoverageTask:
    """One quadrotor coverage environment with the grid core's interface at ``num_envs = 1``.

    It satisfies :class:`~hrgl_bench.agents.base.GridState` (``config, map, num_envs, num_actions, pos,
    battery, coverage``) and mirrors :class:`~hrgl_bench.envs.grid.core.GridCore`'s ``reset / observe / step /
    step_one / metrics / metrics_of / done``, so the grid's policies and episode runner drive it unchanged.
    ``battery`` is a float number of grid action units (see the module docstring).
    """

    def __init__(self, config: TaskConfig, quadrotor: QuadrotorConfig | None = None, *, seed: int | None = None,
                 gmap: GridMap | None = None, render: bool = False):
        self.config = config
        self.quad = quad = quadrotor or QuadrotorConfig()
        self.map = load_core_map(config, 1, gmap)
        check_low_buildings(self.map, quad.altitude)
        self.num_envs = 1
        self.mode = ActionMode(quad.action_mode)
        self.actions = config.actions
        self.num_actions = len(self.actions)
        self.moves = build_move_tables(self.map, self.actions)
        # The grid's mask rule over the grid's action set, on the cell the vehicle is in and its battery in
        # grid action units: one implementation for both variants.
        self.masker = task_masker(config, self.map, self.moves)
        self.coverage = CoverageTracker(layout_for(self.map, config), 1, config.global_pool, config.milestones)
        self.observer = ObservationBuilder(self.map, config, self.coverage.layout)
        self.landing_cells = np.flatnonzero(self.map.landing)
        self.max_steps = config.max_steps if config.max_steps is not None else np.iinfo(np.int32).max
        self.render_enabled = render
        self.scene = self._build_scene(render)
        self.frame = self.scene.frame
        self.physics = mjcf.Physics.from_mjcf_model(self.scene.root)
        self.model: mujoco.MjModel = self.physics.model.ptr
        self.data: mujoco.MjData = self.physics.data.ptr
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
        self._timing()
        self.world = self._world_box()
        self._set_loop_limits()
        self._obs = self.observer.allocate(1)
        self._obs["vehicle"] = np.zeros((1, VEHICLE_STATE_SIZE), dtype=np.float32)
        self.starts = EpisodeStarts(self.config, self.map, 1)
        self.pos = np.zeros(1, dtype=np.int64)
        self.battery = np.zeros(1, dtype=np.float64)
        self.steps = np.zeros(1, dtype=np.int32)
        self.landed = np.zeros(1, dtype=bool)
        self.crashed = np.zeros(1, dtype=bool)
        self.done = np.ones(1, dtype=bool)
        self.safety_activations = np.zeros(1, dtype=np.int32)
        self.nfz_entries = np.zeros(1, dtype=np.int32)
        self.return_reward = np.zeros(1, dtype=np.float64)
        self.start_cell = self.start_battery = 0
        self.outcome = Outcome.RUNNING
        self.divergence = ""
        self.energy_used = 0.0
        self.last_action_time = 0.0
        self._milestone_keys = [milestone_key(m) for m in config.milestones]
        self._renderer: mujoco.Renderer | None = None
        self._target_ids: np.ndarray | None = None
        self._vehicle_state = np.zeros(VEHICLE_STATE_SIZE, dtype=np.float32)
        self.tick_hooks: list[TaskHook] = []
        self.reset_hooks: list[TaskHook] = []
        self.position_error = np.zeros(3)
        self._nav_target = (0.0, 0.0, 0.0)
        self.seed(seed)

    # --- construction ---------------------------------------------------------------------------------

    def _build_scene(self, render: bool) -> SceneModel:
        scene_map = self.map
        if render and self.config.random_targets:
            # Episode targets then vary: draw every cell that can hold one, and hide the others per episode.
            eligible = target_eligible_cells(self.map, self.config.sensor_half_size)
            scene_map = replace(self.map, target=eligible.copy(), _cache={})
        height, width = self.quad.render_size
        defaults = SceneParams()
        offscreen = (max(defaults.offscreen_size[0], width), max(defaults.offscreen_size[1], height))
        # Target geoms cost kinematics time every physics step, so they exist only when someone looks.
        params = SceneParams(vehicle=self.quad.vehicle, draw_targets=render, offscreen_size=offscreen)
        return build_scene(scene_map, params)

    def _bind_handles(self) -> None:
        model, data, binding = self.model, self.data, self.follower.binding
        self._body = binding.body_id
        self._qpos = data.qpos[binding.qpos_adr:binding.qpos_adr + 7]
        self._qvel = data.qvel[binding.qvel_adr:binding.qvel_adr + 6]
        self._xyz = data.qpos[binding.qpos_adr:binding.qpos_adr + 3]
        self._vehicle_geoms = frozenset(np.flatnonzero(model.geom_bodyid == self._body).tolist())
        self._ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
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
        quad = self.quad
        self._loop.set_limits(
            self.world, self.frame, joules_per_tick=(self.energy.base_power * self.tick,
                                                     self.energy.rotor_coef * self.tick),
            unit_energy=self.unit_energy, rings_scale=self._rings_scale, max_rings=self.sensor.max_rings,
            arrival=(quad.arrival_tolerance, quad.arrival_speed), near_ground=quad.vehicle.rest_height + NEAR_GROUND)

    def _world_box(self) -> WorldBox:
        half_x, half_y = self.frame.half_extent
        margin = self.scene.params.margin_cells * self.map.cell_size
        tallest = float(self.map.heights.max()) if self.map.obstacle.any() else 0.0
        return WorldBox(half_x + margin, half_y + margin, -1.0, max(self.quad.ceiling, tallest) + 50.0)

    # --- spaces ---------------------------------------------------------------------------------------

    def vehicle_space(self) -> gym.spaces.Box:
        """Bounds of the ``vehicle`` key: the world box, unit quaternions and the divergence limits, all of
        which end the episode before they are crossed."""
        box, speed, rate = self.world, self.quad.divergence_speed, self.quad.divergence_rate
        low = [-box.x, -box.y, box.z_low, -1.0, -1.0, -1.0, -1.0] + [-speed] * 3 + [-rate] * 3
        high = [box.x, box.y, box.z_high, 1.0, 1.0, 1.0, 1.0] + [speed] * 3 + [rate] * 3
        return gym.spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32)

    def observation_space(self) -> gym.spaces.Dict:
        spaces = dict(self.observer.shape.space().spaces)
        spaces["vehicle"] = self.vehicle_space()
        return gym.spaces.Dict(spaces)

    def action_space(self) -> gym.spaces.Space:
        if self.mode is ActionMode.WAYPOINT:
            return gym.spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        return gym.spaces.Discrete(self.num_actions)

    # --- episodes -------------------------------------------------------------------------------------

    def seed(self, seed: int | None) -> None:
        """The grid core's env 0 draws for the same seed (:class:`EpisodeStarts`), so both variants start the
        same episodes."""
        self.starts.seed(seed)

    def reset(self, envs: np.ndarray | None = None, observe: bool = True) -> dict[str, np.ndarray] | None:
        """Start a new episode (``envs`` may only name env 0); returns the observation buffers if asked."""
        chosen = [0] if envs is None else np.asarray(envs).reshape(-1).tolist()
        if any(env != 0 for env in chosen):
            raise ValueError(f"a quadrotor task holds one env (0); cannot reset envs {chosen}")
        if not chosen:
            return self.observe() if observe else None
        env0 = np.zeros(1, dtype=np.int64)
        battery, start = self.starts.draw(env0)
        self.coverage.reset(env0, self.starts.targets(env0))
        self.battery[0] = float(battery[0])
        self.pos[0] = start[0]
        self.start_cell, self.start_battery = int(start[0]), int(battery[0])
        for array in (self.steps, self.safety_activations, self.nfz_entries, self.return_reward):
            array[0] = 0
        self.landed[0] = self.crashed[0] = self.done[0] = False
        self.outcome, self.divergence = Outcome.RUNNING, ""
        self.energy_used = self.last_action_time = 0.0
        self._place_vehicle(*divmod(int(self.pos[0]), self.map.shape[1]))
        for hook in self.reset_hooks:
            hook(self)
        self._sense_position()
        return self.observe() if observe else None

    def _place_vehicle(self, row: int, col: int) -> None:
        mujoco.mj_resetData(self.model, self.data)
        x, y = self.frame.cell_to_xy(row, col)
        self._qpos[:] = (x, y, self.quad.altitude, 1.0, 0.0, 0.0, 0.0)
        self._qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.follower.reset()
        self._nav_target = tuple(self._xyz.tolist())
        self._start_cell = (row, col)
        self._cell = (row, col)
        self._rings = self._rings_at(self.quad.altitude)
        self._armed = False
        self._landing = False
        self._in_nfz = False
        self._step_reward = 0.0
        self._vehicle_state = self._read_vehicle_state()

    def observe(self) -> dict[str, np.ndarray]:
        self.observer.build(self._obs, self.pos, self.coverage, self.battery)
        self._obs["vehicle"][0] = self._vehicle_state
        return self._obs

    # --- actions --------------------------------------------------------------------------------------

    def budget(self) -> np.ndarray:
        """(1,) whole grid actions the battery (or ``max_steps``) still allows."""
        return np.minimum(np.floor(self.battery), self.max_steps - self.steps)

    def action_masks(self) -> np.ndarray:
        """(1, A) bool: the grid's allowed discrete actions now (:mod:`hrgl_bench.envs.masks`)."""
        return self.masker(self.pos, self.budget())

    def check_action(self, action) -> int | np.ndarray:
        """The action as an int (discrete) or a float64 (3,) array (waypoint); ValueError if it is not one."""
        if self.mode is ActionMode.WAYPOINT:
            return self._checked_waypoint(action)
        return self._checked_discrete(action)

    def _checked_discrete(self, action) -> int:
        return check_discrete_action(action, self.num_actions)

    def _checked_waypoint(self, action) -> np.ndarray:
        try:
            values = np.asarray(action, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"waypoint action {action!r} is not an array of 3 numbers") from None
        if values.shape != (3,):
            raise ValueError(f"waypoint actions have shape (3,), got {np.shape(action)}")
        if not np.isfinite(values).all():
            raise ValueError(f"waypoint action {values.tolist()} contains NaN or inf")
        if np.abs(values).max() > 1.0 + 1e-6:
            raise ValueError(f"waypoint action {values.tolist()} is outside the action space Box(-1, 1, (3,))")
        return np.clip(values, -1.0, 1.0)

    def step(self, actions, active: np.ndarray | None = None, *, checked: bool = False) -> StepResult:
        """:meth:`GridCore.step` for the one env: ``actions`` is shape (1,) (discrete) or (1, 3) (waypoint).

        ``checked`` is accepted for the grid core's signature; flight actions are always validated (it is
        cheap next to the flight).
        """
        live = True if active is None else bool(np.asarray(active).reshape(-1)[0])
        if not live:
            zero = np.zeros(1, dtype=bool)
            return StepResult(np.zeros(1), zero, zero.copy(), np.zeros(1, dtype=np.int32), zero.copy())
        action = np.asarray(actions)
        action = action.reshape(3) if self.mode is ActionMode.WAYPOINT else action.reshape(())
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
        time_before = float(self.data.time)
        refused = False
        outcome = self._check_state()
        if outcome is None:
            if self.mode is ActionMode.WAYPOINT:
                outcome = self._fly_waypoint(action)
            else:
                outcome, refused = self._fly_discrete(action)
        if outcome is None:
            outcome = self._finish_action()
        if outcome is not Outcome.DIVERGED:
            self._sense_position()
        self.last_action_time = float(self.data.time) - time_before if outcome is not Outcome.DIVERGED else 0.0
        return self._settle(outcome, refused)

    def _fly_discrete(self, index: int) -> tuple[Outcome | None, bool]:
        action = self.actions[index]
        key = int(self.pos[0]) * self.num_actions + index
        cell = int(self.moves.next_cell.flat[key])
        refused = bool(self.moves.refused.flat[key])
        row, col = divmod(cell, self.map.shape[1])
        if bool(self.moves.lands.flat[key]):
            return self._land(row, col), False
        x, y = self.frame.cell_to_xy(row, col)
        self._steer((x, y, self.quad.altitude))
        if refused or action == Action.HOVER:
            return self._fly(self.hold_ticks, arrive=False), refused
        return self._fly(self.timeout_ticks, arrive=True), False

    def _land(self, row: int, col: int) -> Outcome | None:
        x, y = self.frame.cell_to_xy(row, col)
        self._landing = True
        self._steer((x, y, self.quad.vehicle.rest_height - self.quad.landing_depth))
        outcome = self._fly(self.timeout_ticks, arrive=False)
        # A descent that has not touched down by the timeout leaves the vehicle low; the next action climbs.
        self._landing = False
        return outcome

    def _fly_waypoint(self, offset: np.ndarray) -> Outcome | None:
        quad, cs = self.quad, self.map.cell_size
        reach = quad.waypoint_reach * cs
        target = self._xyz + self.position_error + offset * (reach, reach, quad.climb)
        h, w = self.map.shape
        (x_lo, y_hi), (x_hi, y_lo) = self.frame.cell_to_xy(0, 0), self.frame.cell_to_xy(h - 1, w - 1)
        target[0] = min(max(target[0], x_lo), x_hi)
        target[1] = min(max(target[1], y_lo), y_hi)
        target[2] = min(max(target[2], 0.0), quad.ceiling)
        self._steer(target)
        return self._fly(self.waypoint_ticks, arrive=True)

    def _steer(self, target) -> None:
        """Fly to ``target``, given in the navigation frame (the follower gets it shifted by -position_error)."""
        x, y, z = (float(v) for v in target)
        self._nav_target = (x, y, z)
        ex, ey, ez = self.position_error.tolist()
        self.follower.set_target((x - ex, y - ey, z - ez))

    def _sense_position(self) -> None:
        """With a position error, the cell the agent observes (``pos``) is the navigation estimate's."""
        if not self.position_error.any():
            return
        x, y, _ = (self._xyz + self.position_error).tolist()
        if not (math.isfinite(x) and math.isfinite(y)):
            return
        row, col = self.frame.xy_to_cell(x, y)
        h, w = self.map.shape
        self.pos[0] = min(max(row, 0), h - 1) * w + min(max(col, 0), w - 1)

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
                ex, ey, ez = self.position_error.tolist()
                nav_x, nav_y, nav_z = self._nav_target
                self.follower.set_target((nav_x - ex, nav_y - ey, nav_z - ez))
            ticks, events = loop.run(1 if hooks else left, arrive)
            left -= ticks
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
            outcome = self._contact_outcome(float(state[flight.F_CONTACT_APPROACH]))
            if outcome is not None:
                return outcome, True
        if events & flight.EV_VIEW:
            x, y, z = self._xyz.tolist()
            cell = (int(state[flight.F_ROW]), int(state[flight.F_COL]))
            outcome = self._enter(cell, int(state[flight.F_RINGS]), x, y, z)
            if outcome is not None:
                return outcome, True
        if events & flight.EV_BATTERY:
            return Outcome.BATTERY, True
        return None, bool(events & flight.EV_ARRIVED)

    def _enter(self, cell: tuple[int, int], rings: int, x: float, y: float, z: float) -> Outcome | None:
        """The view changed: a new cell (NFZ bookkeeping, position) and/or a new footprint size."""
        moved = cell != self._cell
        self._cell, self._rings = cell, rings
        if moved:
            row, col = cell
            h, w = self.map.shape
            inside = 0 <= row < h and 0 <= col < w
            self.pos[0] = min(max(row, 0), h - 1) * w + min(max(col, 0), w - 1)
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

    def _sense(self, x: float, y: float, z: float) -> None:
        if not self._armed or self._landing:
            return
        row, col = self._cell
        newly = self.sensor.cover(self.coverage, np.array((x, y, z)), row, col, self._rings, int(self.steps[0]))
        self._step_reward += self.config.reward.coverage * newly

    def _contact_outcome(self, approach: float) -> Outcome | None:
        touchdown = False
        for g1, g2 in self.data.contact.geom[:self.data.ncon].tolist():
            if g1 in self._vehicle_geoms:
                other = g2
            elif g2 in self._vehicle_geoms:
                other = g1
            else:
                continue
            if other != self._ground:
                return Outcome.COLLISION
            touchdown = True
        return self._touchdown(approach) if touchdown else None

    def _touchdown(self, speed: float) -> Outcome:
        row, col = self._cell
        h, w = self.map.shape
        on_pad = 0 <= row < h and 0 <= col < w and bool(self.map.landing[row, col])
        if not on_pad:
            return Outcome.GROUND
        return Outcome.LANDED if speed <= self.quad.landing_speed else Outcome.HARD_LANDING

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
        """Empty if the state is sound, else why not (the checks every control tick cannot afford)."""
        counts = self._loop.warning_counts
        if counts.any():
            raised = [warning.name for warning in ALL_WARNINGS if counts[int(warning)]]
            return f"MuJoCo warning(s) {', '.join(raised)}"
        if not (np.isfinite(self._qpos).all() and np.isfinite(self._qvel).all()):
            return "non-finite position or velocity"
        speed = float(np.linalg.norm(self._qvel[:3]))
        if speed > self.quad.divergence_speed:
            return f"speed {speed:.3g} m/s exceeds divergence_speed {self.quad.divergence_speed:g}"
        rate = float(np.abs(self._qvel[3:]).max())
        if rate > self.quad.divergence_rate:
            return f"body rate {rate:.3g} rad/s exceeds divergence_rate {self.quad.divergence_rate:g}"
        x, y, z = self._xyz.tolist()
        box = self.world
        if not (-box.x < x < box.x and -box.y < y < box.y and box.z_low < z < box.z_high):
            return f"left the world box at ({x:.3g}, {y:.3g}, {z:.3g})"
        return ""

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
        """:meth:`GridCore.metrics` for the one env (arrays of shape (1,))."""
        return {key: np.array([value]) for key, value in self.metrics_of(0).items()
                if not isinstance(value, str)}

    def metrics_of(self, env: int = 0) -> dict[str, Any]:
        """The grid's per-episode metrics, plus the flight's: termination, divergence, nfz_entries,
        flight_time (s), energy (J), action_time (s of the last action)."""
        cov = self.coverage
        coverage = int(cov.covered[0]) / int(cov.total[0])
        landed = bool(self.landed[0])
        out: dict[str, Any] = {
            "coverage": coverage, "landed": landed, "crashed": bool(self.crashed[0]), "cral": coverage * landed,
            "steps": int(self.steps[0]), "battery": float(self.battery[0]),
            "safety_activations": int(self.safety_activations[0]), "return": float(self.return_reward[0]),
            "start_cell": self.start_cell, "start_battery": self.start_battery,
        }
        for key, step in zip(self._milestone_keys, cov.milestone_step[0].tolist(), strict=True):
            out[key] = step
        out.update({"termination": self.outcome.value, "divergence": self.divergence,
                    "nfz_entries": int(self.nfz_entries[0]), "flight_time": float(self.data.time),
                    "energy": float(self.energy_used), "action_time": float(self.last_action_time)})
        return out

    def cell_of(self, env: int = 0) -> tuple[int, int]:
        return tuple(int(v) for v in divmod(int(self.pos[0]), self.map.shape[1]))

    def estimated_position(self) -> np.ndarray:
        """The navigation estimate of the vehicle's position (world m): the truth plus ``position_error``. What a
        policy flying ``waypoint`` offsets should aim from (the offsets are taken from it)."""
        return self._xyz + self.position_error

    # --- rendering ------------------------------------------------------------------------------------

    def render(self) -> np.ndarray:
        """The top camera's view, ``render_size`` (height, width, 3) uint8, targets coloured by coverage."""
        if not self.render_enabled:
            raise RuntimeError("this task was built without render=True: its scene has no target geoms")
        if self._renderer is None:
            height, width = self.quad.render_size
            self._renderer = mujoco.Renderer(self.model, height, width)
            self._target_ids = self.scene.target_geom_ids(self.model)
        self._recolour_targets()
        self._renderer.update_scene(self.data, camera=self.scene.top_camera_name)
        return self._renderer.render()

    def _recolour_targets(self) -> None:
        ids, params = self._target_ids, self.scene.params
        targets, uncovered = self.coverage.target_map(0), self.coverage.uncovered_map(0)
        hidden = params.target_rgba[:3] + (0.0,)
        set_geom_rgba(self.model, ids[~targets], hidden)
        set_geom_rgba(self.model, ids[targets & uncovered], params.target_rgba)
        set_geom_rgba(self.model, ids[targets & ~uncovered], params.covered_rgba)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _rings_at(self, height: float) -> int:
        return min(max(self.camera.rings(height), 0), self.sensor.max_rings)


class QuadrotorCoverageEnv(gym.Env):
    """UAV coverage path planning flown by a MuJoCo quadrotor (see the module docstring).

    * Actions: ``Discrete(6)`` (the grid's; ``Discrete(5)`` without hover) or, with ``action_mode="waypoint"``,
      ``Box(-1, 1, (3,))``.
    * Observation: the grid's ``Dict(local, global, battery, position)`` plus ``vehicle`` (13,).
    * ``info``: the grid's metrics plus termination, divergence, nfz_entries, flight_time, energy, action_time.

    Keyword arguments are :class:`~hrgl_bench.envs.config.TaskConfig` or :class:`QuadrotorConfig` fields.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: TaskConfig | None = None, quadrotor: QuadrotorConfig | None = None,
                 render_mode: str | None = None, gmap: GridMap | None = None, **overrides: Any):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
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
        return first_observation(self.task.reset()), self._info()

    def step(self, action):
        if self.task.done[0]:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        reward, terminated, truncated = self.task.step_one(action)
        return first_observation(self.task.observe()), reward, terminated, truncated, self._info()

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


def first_observation(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Env 0's observation as fresh arrays (the task's buffers are overwritten by the next step)."""
    return {key: value[0].copy() for key, value in obs.items()}
