"""The quadrotor's electrical power and the battery unit it is counted in.

Power
-----
Electrical power is ``P = avionics_power + sum_i f_i^1.5 / (FoM * eta * sqrt(2 rho A))`` for rotor thrusts
``f_i``: momentum theory's ideal induced power per rotor of disc area ``A`` (the prop radius), divided by a
rotor figure of merit and the motor/ESC efficiency; the avionics term is the cost of flight time itself. The
default 1.25 kg vehicle hovers at about 140 W.

Battery units
-------------
The battery is counted in *grid action units*, so its observation channel (battery / the range's maximum) means
what it means on the grid. One unit is calibrated once per configuration (:func:`calibrate_flight`) by flying
the reference actions in an empty world: the largest of the energies of a one-cell move (hover to hover, until
arrival), a hover for that move's duration (the *step period*) and a landing from the nominal altitude. So no
reference action costs more than one unit (a hover about 0.92, a landing about 0.7 with the defaults); a move
that starts with speed left from the last one (within the arrival tolerance) can cost up to about 1 % more,
which the cheaper hovers and landings more than repay, so a budget that a grid planner keeps in actions is not
overdrawn by normal flight. ``battery`` is the float number of units left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mujoco

from hrgl_bench.envs.quadrotor.config import EnergyParams, QuadrotorConfig
from hrgl_bench.envs.quadrotor.controller import WaypointFollower, bind_follower
from hrgl_bench.envs.quadrotor.vehicle import AIRFRAME_BODY, VehicleParams, load_vehicle_mjcf

# The simulated seconds a calibration flight may take before the configuration is declared unflyable.
CALIBRATION_LIMIT_S = 60.0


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
