"""The quadrotor variant's configuration: its action modes, episode outcomes and :class:`QuadrotorConfig`.

Everything here is plain data and its checks; the flight (:mod:`~hrgl_bench.envs.quadrotor.task`), the energy
model (:mod:`~hrgl_bench.envs.quadrotor.energy`) and the gymnasium env (:mod:`~hrgl_bench.envs.quadrotor.env`)
read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from enum import StrEnum
from typing import Any

import numpy as np

from hrgl_bench.envs.quadrotor.avoidance import AvoidanceParams
from hrgl_bench.envs.quadrotor.controller import ControllerParams
from hrgl_bench.envs.quadrotor.vehicle import VehicleParams
from hrgl_bench.maps.gridmap import GridMap, MapError


class ActionMode(StrEnum):
    DISCRETE = "discrete"
    WAYPOINT = "waypoint"
    ROUTE = "route"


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
    """Electrical power model (see :mod:`~hrgl_bench.envs.quadrotor.energy`).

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
class QuadrotorConfig:
    """Everything about the quadrotor variant that the grid's :class:`TaskConfig` does not hold.

    Attributes:
        action_mode: ``"discrete"`` (the grid's actions), ``"waypoint"`` (continuous targets) or ``"route"``
            (a polyline of leg ends flown without stopping at its corners: the waypoint low level's flights).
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
        return_reserve: the return rule prices each move of the flight home at the measured cost plus this many
            times its excess over the nominal move (see :meth:`~hrgl_bench.envs.quadrotor.energy.EnduranceEstimate.
            moves_left`): 1 counts the disturbance seen so far twice on the way home.
        return_spread: the flight home also keeps this many standard deviations of the measured per-cell move
            cost (beyond normal flight's spread) per move home: gusts and a drifting navigation error make runs of
            moves dearer together, and a flight at its mask's edge must survive such a run.
        vehicle, controller, energy: the airframe, its flight controller and the power model.
        avoidance: the follower's range-sensed obstacle avoidance (:mod:`~hrgl_bench.envs.quadrotor.avoidance`).
        precision_landing: the landing descent flies to the pad's own position (a downward camera's fix on its
            marker), not to the navigation estimate's, so a navigation error does not move the touchdown.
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
    return_reserve: float = 1.0
    return_spread: float = 1.0
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    energy: EnergyParams = field(default_factory=EnergyParams)
    avoidance: AvoidanceParams = field(default_factory=AvoidanceParams)
    precision_landing: bool = True

    def __post_init__(self) -> None:
        ActionMode(self.action_mode)
        positive = ("altitude", "arrival_tolerance", "arrival_speed", "timeout_factor", "landing_speed",
                    "waypoint_reach", "divergence_speed", "divergence_rate")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"QuadrotorConfig.{name} must be positive, got {getattr(self, name)}")
        if self.control_period < 1 or self.corner_tolerance < 0 or self.landing_depth < 0:
            raise ValueError("control_period must be >= 1 and corner_tolerance, landing_depth >= 0")
        for name in ("return_reserve", "return_spread"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"QuadrotorConfig.{name} must be >= 0, got {getattr(self, name)}")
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

