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

The return rule
---------------
The budget the return rule keeps (:meth:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask.budget`) is priced
by :class:`EnduranceEstimate`: the energy per metre and per second fitted to the flight so far, and its seconds per
metre, give what one more grid move costs, and the flight home keeps a reserve of ``return_reserve`` times the
excess of that cost over the nominal move, once more per move home; ``return_spread`` standard deviations of the
per-cell move cost seen so far, per move home (consecutive moves' costs are correlated: a gust or a drifting
navigation error lasts several moves, so their deviations add up); and once the costliest move seen so far
beyond that price. Gusts make single moves cost two or three times the average, and the next may come on the way
home (measured: agents flying their mask's edge under Urban's gusts ran dry after one such move, or after a run
of them against the wind on the way home). Spread and dear moves within :data:`WORST_MOVE_TOLERANCE` of the price
are normal flight's and keep nothing. A disturbed vehicle that spends more per action than the calibration (wind,
more mass, weaker rotors) so turns home in time; an undisturbed one keeps the grid's budget exactly (its moves cost
within :data:`WORST_MOVE_TOLERANCE` of the calibration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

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


PRIOR_WEIGHT = 2.0
"""How many nominal moves and hovers the calibration's rates count as, before the flight's own samples."""


WORST_MOVE_TOLERANCE = 0.05
"""A move dearer than the price of a move home by at most this fraction is not kept in reserve again: normal
flight's spread (a move started with speed left costs up to about 1% more than the calibration's)."""


HEADINGS = 4
"""Compass sectors (east, north, west, south) in which the seconds per metre are measured apart: against the wind a
move takes longer, and the flight home may have to go that way."""


def heading_of(dx: float, dy: float) -> int:
    """The compass sector (0 east, 1 north, 2 west, 3 south) of a horizontal displacement."""
    return int(np.argmax([dx, dy, -dx, -dy]))


@dataclass
class EnduranceEstimate:
    """What the flight so far says a grid move costs: energy per metre and per second, and seconds per metre.

    Every action is a sample ``(metres, seconds, joules)`` (the odometer's horizontal distance, the flight time and
    the energy drawn) and, if it flew at least half a cell, its heading. ``joules = per_metre * metres + per_second *
    seconds`` is fitted to the samples by least squares, starting from :data:`PRIOR_WEIGHT` copies of the
    calibration's nominal move and hover (so the first actions neither divide by zero nor swing the fit). The seconds
    per metre are the time over the distance of the moving samples, overall and per compass sector, each starting
    from the same prior moves. A disturbance that costs energy (a heavier or weaker vehicle, wind) shows in the fit;
    one that slows the vehicle (a head wind, timeouts) in the seconds per metre.

    One grid move costs ``(per_metre + per_second * seconds_per_metre) * cell``; a move home is priced at the slowest
    sector's seconds per metre (the way home may lie against the wind). In undisturbed flight both are the
    calibration's move energy, one battery unit.
    """

    cell_size: float
    prior: FlightCalibration

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        cal, cs, w = self.prior, self.cell_size, PRIOR_WEIGHT
        # Normal equations of the fit: sums over samples of [m, s]^T [m, s] and [m, s]^T J.
        self._gram = w * (np.outer([cs, cal.step_period], [cs, cal.step_period])
                          + np.outer([0.0, cal.step_period], [0.0, cal.step_period]))
        self._rhs = w * (np.array([cs, cal.step_period]) * cal.move_energy
                         + np.array([0.0, cal.step_period]) * cal.hover_energy)
        self._moving = np.array([w * cs, w * cal.step_period])
        self._sectors = np.tile(self._moving, (HEADINGS, 1))
        self._worst_move = cal.move_energy
        self._cell_costs = np.zeros(3)  # count, sum and sum of squares of the moving samples' joules per cell

    def record(self, metres: float, seconds: float, joules: float, heading: int | None = None) -> None:
        """One action's sample; ``heading`` (:func:`heading_of`) is the sector it moved in."""
        if not (metres >= 0 and seconds >= 0 and joules >= 0):
            raise ValueError(f"an endurance sample needs metres, seconds, joules >= 0, got {metres}, {seconds}, "
                             f"{joules}")
        x = np.array([metres, seconds])
        self._gram += np.outer(x, x)
        self._rhs += x * joules
        if metres >= 0.5 * self.cell_size:
            self._moving += x
            per_cell = joules * self.cell_size / metres
            self._worst_move = max(self._worst_move, per_cell)
            self._cell_costs += (1.0, per_cell, per_cell * per_cell)
            if heading is not None:
                self._sectors[heading] += x

    def rates(self) -> tuple[float, float]:
        """(J per metre, J per second) of the flight so far; neither below zero (a negative rate is noise)."""
        per_metre, per_second = np.linalg.solve(self._gram, self._rhs)
        return max(float(per_metre), 0.0), max(float(per_second), 0.0)

    @property
    def seconds_per_metre(self) -> float:
        return float(self._moving[1] / self._moving[0])

    @property
    def slowest_seconds_per_metre(self) -> float:
        """The seconds per metre of the slowest compass sector (never below the flight's own)."""
        return max(float((self._sectors[:, 1] / self._sectors[:, 0]).max()), self.seconds_per_metre)

    def move_energy(self, seconds_per_metre: float | None = None) -> float:
        """Joules one grid move (a cell of travel) costs at the rates of the flight so far (at ``seconds_per_metre``,
        default the flight's own)."""
        per_metre, per_second = self.rates()
        pace = self.seconds_per_metre if seconds_per_metre is None else seconds_per_metre
        return (per_metre + per_second * pace) * self.cell_size

    @property
    def worst_move(self) -> float:
        """Joules per cell of travel of the costliest moving sample so far (the calibrated move before any)."""
        return self._worst_move

    @property
    def move_spread(self) -> float:
        """Standard deviation of the moving samples' joules per cell of travel (0 before two samples)."""
        n, total, squares = self._cell_costs
        if n < 2:
            return 0.0
        return math.sqrt(max(squares / n - (total / n) ** 2, 0.0) * n / (n - 1))

    def moves_left(self, joules_left: float, moves_home: float, reserve: float, spread: float = 0.0) -> float:
        """Grid moves ``joules_left`` affords at the measured cost, keeping what the ``moves_home`` (the moves to a
        landing cell and the landing) will need beyond that: each move home is priced at the slowest sector's pace,
        plus ``reserve`` times its excess over the nominal move (the disturbance seen so far may be worse on the way
        home); ``spread`` times the per-cell cost's standard deviation beyond :data:`WORST_MOVE_TOLERANCE` of the
        price, times ``moves_home`` (a run of dear moves: the costs of consecutive moves are correlated, so the
        deviations add up, they do not average out); and, once, what the costliest move seen
        so far cost beyond that price, if more than that tolerance (one such move may come on the way home).
        Undisturbed flight has no excess, no slow sector, no spread and no dear move, so it keeps the grid's
        budget."""
        cost = self.move_energy()
        home = self.move_energy(self.slowest_seconds_per_metre)
        price = home + reserve * max(home - self.prior.move_energy, 0.0)
        tolerance = WORST_MOVE_TOLERANCE * price
        dear = self._worst_move - price if self._worst_move > price + tolerance else 0.0
        # Times the moves home, not their square root: the disturbances are slow processes (gusts, a navigation
        # error that drifts for a minute), so the costs of the moves home rise and fall together, not as
        # independent draws; the sum of n such moves deviates up to n times one move's deviation.
        runs = spread * max(self.move_spread - tolerance, 0.0) * max(moves_home, 0.0)
        return joules_left / cost - (moves_home * (price - cost) + runs + dear) / cost
