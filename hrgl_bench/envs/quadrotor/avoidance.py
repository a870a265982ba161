"""The follower's obstacle-avoidance layer: a range-sensed safety filter on the commanded horizontal velocity.

The vehicle flies to targets given in its navigation frame, so a navigation error (GNSS drift: the ``noise``
robustness variant) moves the true path by that error, toward buildings as often as away. Current multirotors
carry range sensors (stereo, lidar, sonar) that measure the distance to nearby structure directly, so their
obstacle avoidance does not inherit the navigation error. This layer models that: every controller update it
reads the true clearance between the airframe and each building box near it, and where the commanded velocity,
held, or the vehicle's actual velocity (its momentum, which lags a command that turns away at a corner), would
bring the airframe within ``radius + standoff`` of a box within its braking distance, it limits the commanded
speed toward that box to what can stop before the standoff, flying ``lag`` seconds on at that speed (the
vehicle's response time) and then braking at ``brake`` m/s^2:

    v . n  >=  -(sqrt(brake^2 lag^2 + 2 brake (d - radius - standoff)) - brake lag)

with ``n`` the unit vector from the box's nearest point to the vehicle, ``d`` the distance to it and ``radius``
the airframe's collision radius. Inside the standoff it asks for a speed away from the box of ``push`` times the
depth. A command that passes a box, on a vehicle that passes it too (both straight lines keep the standoff), is
left alone however near, so the layer leaves grid moves alone, which end half a cell from a wall (a test checks
that nominal moves fly the same with and without it), and nearly always the legs of a route, which keep ``radius`` plus
:data:`~hrgl_bench.envs.quadrotor.routes.DEFAULT_MARGIN` from every building (it may act for a moment where the
vehicle swings wide after a rounded corner). The rule is applied to
each box within reach in turn (a corner between two walls gives two constraints).

A box counts where it reaches above the airframe's underside (its top above ``z - skin``): low buildings, flown
over at the nominal altitude, become obstacles only while the vehicle descends beside them. No-fly zones are not
structure and are not avoided here (the agents' masks keep out of them).

The layer's constants are one float64 vector (``A_*`` slots) and the box tops one (H, W) array, read by the
compiled controller (:func:`~hrgl_bench.envs.quadrotor.controller.controller_thrusts`); ``A_ON = 0`` turns it off
(a bare follower, as :class:`~hrgl_bench.envs.quadrotor.controller.WaypointFollower` starts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hrgl_bench.maps.gridmap import GridMap

(A_ON, A_CELL, A_HALF_X, A_HALF_Y, A_ROWS, A_COLS, A_KEEP, A_BRAKE, A_LAG, A_PUSH, A_SKIN, A_SCAN, A_HELD_SPEED,
 A_HELD) = range(14)
AVOID_SIZE = 14
"""Slots of the layer's vector: its constants, then ``A_HELD``, running state that each update writes: 1 when the
layer cut the command to below ``A_HELD_SPEED`` (the vehicle is held off a building short of its target, which the
flight loop then counts as arrived: a move can get no nearer), else 0."""


@dataclass(frozen=True)
class AvoidanceParams:
    """The obstacle-avoidance layer (module docstring).

    Attributes:
        enabled: whether the follower filters its commands (a vehicle without range sensors flies with False).
        standoff: surface clearance kept from a building, m, beyond the airframe's collision radius.
        brake: the deceleration the rule plans with, m/s^2: half the follower's ``max_accel_xy`` (6).
        lag: how long the vehicle keeps its speed after a cut command, s: the velocity loop's time constant
            (1 / ``vel_gain_xy`` = 0.25 s) plus the time to tilt back. The distance flown in it is taken off the
            braking distance (measured: a 4.9 m/s approach began to slow 0.3 s after its command was cut).
        push: speed away from a building per metre inside the standoff, 1/s.
        skin: a building is an obstacle where its top is above the vehicle's centre minus this, m.
    """

    enabled: bool = True
    standoff: float = 0.5
    brake: float = 3.0
    lag: float = 0.3
    push: float = 2.0
    skin: float = 0.5

    def __post_init__(self) -> None:
        if not (self.standoff >= 0 and self.brake > 0 and self.lag >= 0 and self.push >= 0 and self.skin >= 0):
            raise ValueError(f"AvoidanceParams need standoff >= 0, brake > 0, lag >= 0, push >= 0 and skin >= 0, "
                             f"got {self}")


def disabled() -> tuple[np.ndarray, np.ndarray]:
    """The constants and tops of a layer that is off (what a bare follower carries)."""
    return np.zeros(AVOID_SIZE), np.full((1, 1), -np.inf)


def building_tops(gmap: GridMap, min_height: float) -> np.ndarray:
    """(H, W) float64: the top of the building box over each cell, m (the scene gives a 0 m building
    ``min_height``), ``-inf`` where there is none."""
    tops = np.where(gmap.obstacle, np.maximum(np.asarray(gmap.heights, dtype=float), min_height), -np.inf)
    return np.ascontiguousarray(tops, dtype=np.float64)


def pack_avoidance(params: AvoidanceParams, gmap: GridMap, radius: float, max_speed: float,
                   held_speed: float) -> np.ndarray:
    """The layer's constants in the ``A_*`` slots, for a map (its frame: rows downward from +y, as
    :class:`~hrgl_bench.envs.quadrotor.scene.MapFrame`), the airframe's collision radius, the follower's top
    horizontal speed (which bounds the braking distance, so how many cells around the vehicle are scanned) and the
    speed below which a cut command holds the vehicle (the task's arrival speed)."""
    a = np.zeros(AVOID_SIZE)
    if not params.enabled:
        return a
    rows, cols = gmap.shape
    cell = float(gmap.cell_size)
    keep = radius + params.standoff
    reach = keep + stopping_distance(max_speed, params.brake, params.lag)
    a[A_ON], a[A_CELL], a[A_HALF_X], a[A_HALF_Y] = 1.0, cell, cols * cell / 2.0, rows * cell / 2.0
    a[A_ROWS], a[A_COLS], a[A_KEEP], a[A_BRAKE], a[A_LAG] = rows, cols, keep, params.brake, params.lag
    a[A_PUSH], a[A_SKIN], a[A_SCAN] = params.push, params.skin, math.ceil(reach / cell)
    a[A_HELD_SPEED] = held_speed
    return a


@njit(cache=True)
def stopping_distance(speed: float, brake: float, lag: float) -> float:
    """How far a vehicle at ``speed`` flies before it stops: ``lag`` seconds at speed, then braking at ``brake``."""
    return speed * lag + speed * speed / (2.0 * brake)


@njit(cache=True)
def braking_limit(gap: float, brake: float, lag: float) -> float:
    """The highest speed that stops within ``gap`` metres (:func:`stopping_distance` inverted), 0 for no gap."""
    if gap <= 0.0:
        return 0.0
    return math.sqrt(brake * brake * lag * lag + 2.0 * brake * gap) - brake * lag


@njit(cache=True)
def _entry_distance(px: float, py: float, ux: float, uy: float, x_lo: float, y_lo: float, x_hi: float,
                    y_hi: float) -> float:
    """How far along the unit ray ``p + t u`` (t >= 0) it enters the box; 0 inside it, ``inf`` if it misses."""
    t_in, t_out = 0.0, math.inf
    for p, u, lo, hi in ((px, ux, x_lo, x_hi), (py, uy, y_lo, y_hi)):
        if abs(u) < 1e-12:
            if p < lo or p > hi:
                return math.inf
            continue
        t0, t1 = (lo - p) / u, (hi - p) / u
        if t0 > t1:
            t0, t1 = t1, t0
        t_in, t_out = max(t_in, t0), min(t_out, t1)
        if t_in > t_out:
            return math.inf
    return t_in


@njit(cache=True)
def safe_velocity(a: np.ndarray, tops: np.ndarray, px: float, py: float, pz: float, vx: float, vy: float,
                  ux: float, uy: float) -> tuple[float, float]:
    """The commanded horizontal velocity ``(vx, vy)`` filtered by the layer's rule (unchanged when it is off),
    given the vehicle's actual horizontal velocity ``(ux, uy)``; sets ``a[A_HELD]``."""
    if a[A_ON] == 0.0:
        return vx, vy
    wx, wy = vx, vy
    speed = math.sqrt(vx * vx + vy * vy)
    moving = math.sqrt(ux * ux + uy * uy)
    cell, half_x, half_y = a[A_CELL], a[A_HALF_X], a[A_HALF_Y]
    keep, brake, lag, push, floor_z = a[A_KEEP], a[A_BRAKE], a[A_LAG], a[A_PUSH], pz - a[A_SKIN]
    horizon = stopping_distance(speed, brake, lag)
    coast = stopping_distance(moving, brake, lag)
    scan = int(a[A_SCAN])
    col0 = int(math.floor((px + half_x) / cell))
    row0 = int(math.floor((half_y - py) / cell))
    for row in range(max(row0 - scan, 0), min(row0 + scan, int(a[A_ROWS]) - 1) + 1):
        for col in range(max(col0 - scan, 0), min(col0 + scan, int(a[A_COLS]) - 1) + 1):
            if not tops[row, col] > floor_z:
                continue
            x_lo = col * cell - half_x
            y_hi = half_y - row * cell
            dx = px - min(max(px, x_lo), x_lo + cell)
            dy = py - min(max(py, y_hi - cell), y_hi)
            d = math.sqrt(dx * dx + dy * dy)
            if d <= 0.0 or d >= keep + max(horizon, coast):
                continue  # inside the box (a contact, which the loop reports) or beyond braking reach
            nx, ny = dx / d, dy / d
            lo_x, lo_y, hi_x, hi_y = x_lo - keep, y_hi - cell - keep, x_lo + cell + keep, y_hi + keep
            if d < keep:
                least = push * (keep - d)
            elif ((speed > 0.0 and _entry_distance(px, py, vx / speed, vy / speed, lo_x, lo_y, hi_x, hi_y) <= horizon)
                  or (moving > 0.0
                      and _entry_distance(px, py, ux / moving, uy / moving, lo_x, lo_y, hi_x, hi_y) <= coast)):
                # The command's line, or the vehicle's own momentum (a command that turns away at a corner while
                # the velocity loop still lags behind it), would reach the kept square within braking distance.
                least = -braking_limit(d - keep, brake, lag)
            else:
                continue  # the command and the motion pass this box, or stop before it
            along = vx * nx + vy * ny
            if along < least:
                vx += (least - along) * nx
                vy += (least - along) * ny
    cut = vx != wx or vy != wy
    a[A_HELD] = 1.0 if cut and vx * vx + vy * vy < a[A_HELD_SPEED] * a[A_HELD_SPEED] else 0.0
    return vx, vy
