"""How the quadrotor task flies each kind of action: :class:`ActionFlights`, a part of
:class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask` kept apart from the episode and the flight loop.

A discrete action is a move to a neighbouring cell's centre (or a hold, or a landing descent), a ``waypoint``
action a target within the waypoint reach, a ``route`` action a polyline of leg ends passed without stopping
(:mod:`~hrgl_bench.envs.quadrotor.routes`). Every target is given in the navigation frame and handed to the
follower shifted by the navigation error (``position_error``), except a landing descent's with precision landing,
which flies to the pad itself. Each flight then runs the task's compiled flight loop (``_fly``).
"""

from __future__ import annotations

import math

import numpy as np

from hrgl_bench.envs.config import Action
from hrgl_bench.envs.quadrotor.avoidance import A_HELD
from hrgl_bench.envs.quadrotor.config import Outcome
from hrgl_bench.envs.quadrotor.routes import route_length, route_points
from hrgl_bench.envs.quadrotor.spaces import clamp_target


class ActionFlights:
    """The action flights of :class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask` (its attributes:
    the map, frame, follower, flight loop, navigation error and timing)."""

    def _fly_discrete(self, index: int) -> tuple[Outcome | None, bool]:
        action = self.actions[index]
        key = int(self.pos[0]) * self.num_actions + index
        cell = int(self.moves.next_cell.flat[key])
        refused = bool(self.moves.refused.flat[key])
        row, col = self.map.cell_of(cell)
        if bool(self.moves.lands.flat[key]):
            return self._land(row, col), False
        x, y = self.frame.cell_to_xy(row, col)
        self._steer((x, y, self.quad.altitude))
        if refused or action == Action.HOVER:
            return self._fly(self.hold_ticks, arrive=False), refused
        start = int(self.pos[0])
        outcome = self._fly(self.timeout_ticks, arrive=True)
        if outcome is None and self._blocked_in_place(start):
            return self._hold_blocked(start), True
        return outcome, False

    def _blocked_in_place(self, start: int) -> bool:
        """The avoidance layer holds the vehicle off a building, and in its own estimate it has not left the cell
        ``start`` it set off from: the move cannot be flown from where the vehicle truly is. (With a navigation
        error a free neighbour on the map can lie behind a building's face; the held flight ends at once, so
        without this rule the same action would end at once again, frozen in time, up to ``max_steps``.)"""
        return self.follower.avoid[A_HELD] != 0.0 and self._estimated_cell() == start

    def _hold_blocked(self, start: int) -> Outcome | None:
        """A blocked move is refused, as the grid refuses a move into an obstacle: the vehicle holds over the
        centre of the cell it set off from (navigation frame) for the hold period, which costs its time and
        energy, and the navigation error drifts on meanwhile."""
        row, col = self.map.cell_of(start)
        x, y = self.frame.cell_to_xy(row, col)
        self._steer((x, y, self.quad.altitude))
        return self._fly(self.hold_ticks, arrive=False)

    def _land(self, row: int, col: int) -> Outcome | None:
        x, y = self.frame.cell_to_xy(row, col)
        if self.quad.precision_landing:
            outcome = self._centre_over_pad(x, y, self.timeout_ticks)
            if outcome is not None:
                return outcome
        self._landing = True
        self._steer((x, y, self.quad.vehicle.rest_height - self.quad.landing_depth),
                    on_pad=self.quad.precision_landing)
        outcome = self._fly(self.timeout_ticks, arrive=False)
        # A descent that has not touched down by the timeout leaves the vehicle low; the next action climbs.
        self._landing = False
        return outcome

    def _centre_over_pad(self, x: float, y: float, max_ticks: int) -> Outcome | None:
        """Before a precision landing's descent, fly over the pad at (x, y) at the flight altitude, as the
        downward camera's fix on its marker shows it, if the navigation estimate is off by more than the arrival
        tolerance (without an error the vehicle is over the pad already, and nothing is flown). A descent begun
        a few metres off the pad flies the metres while it sinks and touches down moving sideways: a hard
        landing (measured under ``noise``: begun about 10 m off the pad, still 4.9 m/s across at 1.7 m up)."""
        if math.hypot(*self.position_error[:2].tolist()) <= self.quad.arrival_tolerance:
            return None
        self._steer((x, y, self.quad.altitude), on_pad=True)
        return self._fly(max_ticks, arrive=True)

    def _fly_waypoint(self, offset: np.ndarray) -> Outcome | None:
        quad, cs = self.quad, self.map.cell_size
        reach = quad.waypoint_reach * cs
        target = self._xyz + self.position_error + offset * (reach, reach, quad.climb)
        self._steer(self._clamp_target(target))
        return self._fly(self.waypoint_ticks, arrive=True)

    def _fly_route(self, route: np.ndarray) -> tuple[Outcome | None, bool]:
        """Fly the leg ends of ``route`` in turn (rows equal to the one before are skipped), turning toward the
        next one within each row's pass radius and stopping at the last (see :mod:`.routes`); returns the
        outcome and whether the route was refused (blocked before it left its first cell, as a discrete move).

        A route counts as one step per cell the vehicle enters (at least one), so ``max_steps`` and the step
        reward count the cells flown as the grid counts moves; a route that reaches ``max_steps`` ends there. The
        cells are counted in the navigation estimate, the frame the route was planned in (a true path that runs
        along a cell boundary because of a navigation error would otherwise count the cells it grazes). The
        whole route may take ``timeout_factor`` step periods per cell of its length."""
        quad = self.quad
        points = route_points(route)
        length = route_length(self._xyz + self.position_error, points)
        cells = max(1.0, length / float(self.map.cell_size))
        left = max(1, int(math.ceil(quad.timeout_factor * self.calibration.step_period * cells / self.tick)))
        self._route_cells, self._route_cut, self._route_cell = 0, False, self._estimated_cell()
        ground = quad.vehicle.rest_height
        start = int(self.pos[0])
        try:
            outcome = self._fly_legs(points, left, ground)
            if outcome is None and not self._route_cut and self._blocked_in_place(start):
                return self._hold_blocked(start), True
            return outcome, False
        finally:
            extra = max(self._route_cells - 1, 0)
            self.steps[0] += extra
            self._step_reward += self.config.reward.step * extra

    def _fly_legs(self, points: np.ndarray, left: int, ground: float) -> Outcome | None:
        """The legs of :meth:`_fly_route`, within ``left`` ticks in all."""
        quad = self.quad
        for k, (x, y, z, radius) in enumerate(points.tolist()):
            corner = k < len(points) - 1 and radius > 0.0
            # A leg end on the ground is a touchdown on a pad: flown to the pad itself with precision landing.
            on_pad = quad.precision_landing and z <= ground
            time_before = float(self.data.time)
            outcome = self._centre_over_pad(x, y, left) if on_pad else None
            if outcome is not None:
                return outcome
            if corner:
                self._loop.set_arrival(radius, math.inf)
            self._steer(self._clamp_target(np.array([x, y, z])), on_pad=on_pad)
            outcome = self._fly(max(left - self._ticks_since(time_before), 1), arrive=True)
            if corner:
                self._loop.set_arrival(quad.arrival_tolerance, quad.arrival_speed)
            left -= self._ticks_since(time_before)
            if outcome is not None or self._route_cut or left <= 0:
                return outcome
        return None

    def _ticks_since(self, time_before: float) -> int:
        """Control ticks flown since the simulation time ``time_before``."""
        return int(round((float(self.data.time) - time_before) / self.tick))

    def _clamp_target(self, target: np.ndarray) -> np.ndarray:
        return clamp_target(target, self.frame, self.map.shape, self.quad.ceiling)

    def _steer(self, target, *, on_pad: bool = False) -> None:
        """Fly to ``target``, given in the navigation frame (the follower gets it shifted by -position_error).

        ``on_pad``: ``target`` is a landing pad's own position, which the descent sees directly (precision
        landing: the downward camera finds the pad's marker), so the navigation error does not shift it."""
        self._nav_target = tuple(float(v) for v in target)
        self._nav_relative = not on_pad
        self._send_target()

    def _send_target(self) -> None:
        """The follower's target (true world frame) for the navigation target, under the current error."""
        x, y, z = self._nav_target
        if self._nav_relative:
            ex, ey, ez = self.position_error.tolist()
            x, y, z = x - ex, y - ey, z - ez
        self.follower.set_target((x, y, z))

    def _sense_position(self) -> None:
        """With a position error, the cell the agent observes (``pos``) is the navigation estimate's."""
        if not self.position_error.any():
            return
        cell = self._estimated_cell()
        if cell is not None:
            self.pos[0] = cell

    def _estimated_cell(self) -> int | None:
        """The flat cell of the navigation estimate (clamped to the map), None if the estimate is not finite."""
        x, y, _ = (self._xyz + self.position_error).tolist()
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        return self._clamped_cell(*self.frame.xy_to_cell(x, y))

    def _clamped_cell(self, row: int, col: int) -> int:
        """The flat index of the map cell nearest to (row, col): a position off the map is observed at its edge."""
        h, w = self.map.shape
        return min(max(row, 0), h - 1) * w + min(max(col, 0), w - 1)
