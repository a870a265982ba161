"""The quadrotor env's flight loop, compiled: controller, physics and per-tick checks without Python between ticks.

The flight controller runs once every ``control_period`` physics steps (a zero-order hold on the rotor thrusts
between updates, with its integrator and heading ramp told the true period). Controller, physics and the
per-tick checks (MuJoCo's bad-state warnings, the world box, energy, the airframe's contact sensor, the cell and
footprint under the vehicle, battery, arrival) run here, calling MuJoCo's C ``mj_step`` directly; the task
(:mod:`~hrgl_bench.envs.quadrotor.task`) sees only the ticks that raise an event (a new cell or footprint size,
a contact, an empty battery, arrival, divergence), or every tick while tick hooks are installed. Rays are cast
only when the view changes.

One control tick is: the controller (:func:`~hrgl_bench.envs.quadrotor.controller.controller_thrusts`) writes
the rotor thrusts, ``mj_step`` runs ``control_period`` times (a zero-order hold on the thrusts), then the tick is
checked in this order:

1. divergence: one of MuJoCo's bad-state warnings was raised, or the vehicle left the world box (a NaN position
   fails the box test too); the loop stops at once, before the energy of the tick is counted;
2. energy: ``base + coef * sum f_i^1.5`` joules for the tick, drawn from the battery (in grid action units); the
   odometer adds the tick's horizontal distance (speed times the tick's length), which the return rule's
   energy-per-metre estimate reads;
3. contact: the airframe's contact sensor found a contact; the speed it is judged by is the one of the last
   tick before it (by the end of the tick that makes a contact the impact has been absorbed), which the loop
   tracks only near the ground;
4. view: the cell under the vehicle or the footprint size (rings, from the height) changed;
5. battery: empty;
6. arrival: within the arrival tolerance of the target and slower than the arrival speed, or slower than it while
   the obstacle-avoidance layer holds the vehicle off a building short of the target (only if asked). Both are
   judged in the navigation frame (the distance is the same in both; the speed adds the error's drift rate,
   ``F_DRIFT_*``, which the task keeps at 0 without position noise).

The loop returns after the first tick that raises any of these events, with the events as bit flags
(``EV_*``), or when the tick budget is spent; the env handles the events in Python (they are rare: a view
change every few metres) and calls the loop again for the rest of the budget. Its constants and running state
live in two float64 vectors (``L_*`` and ``F_*`` slots) so that a call passes a handful of arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from hrgl_bench.envs.quadrotor.avoidance import A_HELD
from hrgl_bench.envs.quadrotor.controller import S_TX, S_TY, S_TZ, WaypointFollower, controller_thrusts
from hrgl_bench.envs.quadrotor.native import call_mj_step, simulation_handles

EV_DIVERGED, EV_CONTACT, EV_VIEW, EV_BATTERY, EV_ARRIVED = 1, 2, 4, 8, 16

# Constants of the loop.
(L_BOX_X, L_BOX_Y, L_Z_LOW, L_Z_HIGH, L_TICK_BASE_J, L_TICK_ROTOR_J, L_INV_UNIT, L_INV_CELL, L_HALF_COLS,
 L_HALF_ROWS, L_RINGS_SCALE, L_MAX_RINGS, L_ARRIVAL_TOL2, L_ARRIVAL_SPEED2, L_NEAR_GROUND, L_TICK_S) = range(16)
LIMITS_SIZE = 16
# Running state, read and written by the loop; the env seeds it before a flight and reads it after events.
# F_DRIFT_X, F_DRIFT_Y: the navigation error's rate (m/s), which the arrival test adds to the vehicle's velocity.
F_BATTERY, F_USED, F_APPROACH, F_CONTACT_APPROACH, F_ROW, F_COL, F_RINGS, F_ODOMETER, F_DRIFT_X, F_DRIFT_Y = range(10)
STATE_SIZE = 10


@dataclass(frozen=True)
class WorldBox:
    """The region the vehicle may be in before the simulation counts as diverged (the ground's extent)."""

    x: float
    y: float
    z_low: float
    z_high: float


@njit(cache=True)
def fly_ticks(handles: np.ndarray, substeps: int, max_ticks: int, arrive: bool, gains: np.ndarray,
              control: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, avoid: np.ndarray, tops: np.ndarray,
              ctrl: np.ndarray, rotors: np.ndarray,
              warning_counts: np.ndarray, bad_warnings: np.ndarray, sensordata: np.ndarray, contact_adr: int,
              limits: np.ndarray, state: np.ndarray) -> tuple[int, int]:
    """Run up to ``max_ticks`` control ticks; returns ``(ticks run, events of the last one)``."""
    step, model, data = handles[0], handles[1], handles[2]
    lim = limits
    for tick in range(max_ticks):
        f0, f1, f2, f3 = controller_thrusts(gains, control, qpos, qvel, avoid, tops)
        ctrl[rotors[0]], ctrl[rotors[1]], ctrl[rotors[2]], ctrl[rotors[3]] = f0, f1, f2, f3
        for _ in range(substeps):
            call_mj_step(step, model, data)
        x, y, z = qpos[0], qpos[1], qpos[2]
        bad = False
        for w in bad_warnings:
            if warning_counts[w] != 0:
                bad = True
        if bad or not (-lim[L_BOX_X] < x < lim[L_BOX_X] and -lim[L_BOX_Y] < y < lim[L_BOX_Y]
                       and lim[L_Z_LOW] < z < lim[L_Z_HIGH]):
            return tick + 1, EV_DIVERGED
        joules = lim[L_TICK_BASE_J] + lim[L_TICK_ROTOR_J] * (
            f0 * np.sqrt(f0) + f1 * np.sqrt(f1) + f2 * np.sqrt(f2) + f3 * np.sqrt(f3))
        state[F_USED] += joules
        state[F_BATTERY] -= joules * lim[L_INV_UNIT]
        vx, vy, vz = qvel[0], qvel[1], qvel[2]
        state[F_ODOMETER] += np.sqrt(vx * vx + vy * vy) * lim[L_TICK_S]
        events = 0
        if sensordata[contact_adr] > 0.0:
            events |= EV_CONTACT
            state[F_CONTACT_APPROACH] = state[F_APPROACH]
        if z < lim[L_NEAR_GROUND]:
            state[F_APPROACH] = np.sqrt(vx * vx + vy * vy + vz * vz)
        row = np.floor(lim[L_HALF_ROWS] - y * lim[L_INV_CELL])
        col = np.floor(x * lim[L_INV_CELL] + lim[L_HALF_COLS])
        rings = min(max(np.floor(z * lim[L_RINGS_SCALE]), 0.0), lim[L_MAX_RINGS])
        if row != state[F_ROW] or col != state[F_COL] or rings != state[F_RINGS]:
            state[F_ROW], state[F_COL], state[F_RINGS] = row, col, rings
            events |= EV_VIEW
        if state[F_BATTERY] <= 0.0:
            events |= EV_BATTERY
        if arrive:
            dx, dy, dz = x - control[S_TX], y - control[S_TY], z - control[S_TZ]
            # Judged in the navigation frame, as an autopilot sees it: the estimate's velocity is the vehicle's plus
            # the error's drift (a vehicle holding on a drifting estimate is at rest there).
            nx, ny = vx + state[F_DRIFT_X], vy + state[F_DRIFT_Y]
            slow = nx * nx + ny * ny + vz * vz <= lim[L_ARRIVAL_SPEED2]
            # Held off a building by the avoidance layer, short of the target: as near as the move can get.
            if slow and (dx * dx + dy * dy + dz * dz <= lim[L_ARRIVAL_TOL2] or avoid[A_HELD] != 0.0):
                events |= EV_ARRIVED
        if events:
            return tick + 1, events
    return max_ticks, 0


@dataclass(eq=False)
class FlightLoop:
    """The arrays :func:`fly_ticks` works on for one task, bound once (they are views into MuJoCo's data)."""

    follower: WaypointFollower
    substeps: int
    handles: np.ndarray
    ctrl: np.ndarray
    rotors: np.ndarray
    warning_counts: np.ndarray
    bad_warnings: np.ndarray
    sensordata: np.ndarray
    contact_adr: int
    limits: np.ndarray
    state: np.ndarray

    @classmethod
    def bind(cls, model: mujoco.MjModel, data: mujoco.MjData, follower: WaypointFollower, substeps: int,
             bad_warnings: tuple[mujoco.mjtWarning, ...]) -> FlightLoop:
        return cls(follower=follower, substeps=substeps,
                   handles=np.array(simulation_handles(model, data), dtype=np.int64),
                   ctrl=data.ctrl, rotors=np.asarray(follower.binding.actuator_ids, dtype=np.int64),
                   warning_counts=data.warning.number, bad_warnings=np.array([int(w) for w in bad_warnings]),
                   sensordata=data.sensordata, contact_adr=airframe_contact_sensor(model, follower.binding.body_id),
                   limits=np.zeros(LIMITS_SIZE), state=np.zeros(STATE_SIZE))

    def set_limits(self, box, frame, *, joules_per_tick: tuple[float, float], unit_energy: float,
                   rings_scale: float, max_rings: int, arrival: tuple[float, float], near_ground: float,
                   tick_seconds: float) -> None:
        """Fill the loop's constants: the world box (``x, y, z_low, z_high``), the map frame (``cell_size,
        n_rows, n_cols``), the energy of a tick (base, per unit of ``sum f^1.5``), one battery unit (J), the
        footprint's rings per metre of height and their cap, the arrival tolerance and speed, the height
        below which the touchdown speed is tracked, and a tick's length (s)."""
        lim = self.limits
        lim[L_TICK_S] = tick_seconds
        lim[L_BOX_X], lim[L_BOX_Y], lim[L_Z_LOW], lim[L_Z_HIGH] = box.x, box.y, box.z_low, box.z_high
        lim[L_TICK_BASE_J], lim[L_TICK_ROTOR_J] = joules_per_tick
        lim[L_INV_UNIT] = 1.0 / unit_energy
        lim[L_INV_CELL] = 1.0 / frame.cell_size
        lim[L_HALF_COLS], lim[L_HALF_ROWS] = frame.n_cols / 2.0, frame.n_rows / 2.0
        lim[L_RINGS_SCALE], lim[L_MAX_RINGS] = rings_scale, max_rings
        self.set_arrival(*arrival)
        lim[L_NEAR_GROUND] = near_ground

    def set_arrival(self, tolerance: float, speed: float) -> None:
        """The arrival test: within ``tolerance`` m of the target and slower than ``speed`` m/s (``inf``: any
        speed, which a route uses to pass a corner without stopping)."""
        self.limits[L_ARRIVAL_TOL2], self.limits[L_ARRIVAL_SPEED2] = tolerance ** 2, speed ** 2

    def run(self, max_ticks: int, arrive: bool) -> tuple[int, int]:
        """:func:`fly_ticks` on the bound arrays."""
        f = self.follower
        return fly_ticks(self.handles, self.substeps, max_ticks, arrive, f.gains, f.state, f.qpos, f.qvel,
                         f.avoid, f.tops, self.ctrl, self.rotors, self.warning_counts, self.bad_warnings,
                         self.sensordata, self.contact_adr, self.limits, self.state)


def airframe_contact_sensor(model: mujoco.MjModel, body_id: int) -> int:
    """``sensordata`` address of the contact sensor (``data="found"``) on the airframe body ``body_id``."""
    for sensor in range(model.nsensor):
        if (model.sensor_type[sensor] == mujoco.mjtSensor.mjSENS_CONTACT
                and model.sensor_objtype[sensor] == mujoco.mjtObj.mjOBJ_BODY
                and model.sensor_objid[sensor] == body_id
                and model.sensor_reftype[sensor] == mujoco.mjtObj.mjOBJ_UNKNOWN
                and int(model.sensor_intprm[sensor, 0]) == 1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)):
            return int(model.sensor_adr[sensor])
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body_id)
    raise ValueError(f"the model has no <contact body1='{name}' data='found'/> sensor on the airframe; the flight "
                     "loop needs it to see collisions (hrgl_bench/assets/quadrotor.xml has one)")
