"""Routes for the waypoint low level: a grid path shortened into straight legs that clear the buildings.

A route is flown by :class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask` in its ``route`` action mode:
the follower flies to each leg end in turn, switching to the next one once within that corner's pass radius (so it
does not stop at corners), and stops at the last.

Clearance
---------
The scene's collision geoms at the flight altitude are exactly the blocked cells' squares: every obstacle box is a
merged rectangle of whole obstacle cells (:func:`~hrgl_bench.envs.quadrotor.scene.merge_obstacle_rectangles`),
low buildings sit at least 1 m below the nominal altitude and are flown over (not blocked), and NFZ volumes have no
collision but are not to be entered (blocked). So a leg is tested against the occupancy grid's blocked cells, not
against the compiled geoms, and the test is exact: the leg's segment must keep ``clearance`` metres (the vehicle's
collision radius plus a margin) from every blocked cell's square and from the map's edge. The margin absorbs the
follower's tracking error and the overshoot after a rounded corner.

Shortening
----------
Leg ends are cells of the grid path (their centres). Among all such polylines whose legs clear, :func:`shorten`
returns one with the fewest legs, the shortest of those (a dynamic programme over the path's cells: a path of n
cells costs at most n(n-1)/2 leg tests).

Corners
-------
An inner leg end C (reached from B, left toward N) is passed, not stopped at: the follower turns toward N once it is
within the pass radius R of C. The flown curve then cuts the corner inside the triangle (P, C, N), P the point R
before C, so R is the largest of ``(cell/2, cell/4)`` (and at most half of each leg) for which that triangle clears,
else 0 (stop at C): the triangle clears when its chord P-N clears and no blocked square lies inside it (a square
within ``clearance`` of the triangle touches one of its sides, or lies inside it and so has its centre inside).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hrgl_bench.envs.quadrotor.scene import MapFrame
from hrgl_bench.maps.gridmap import GridMap

DEFAULT_MARGIN = 1.0
"""Metres kept between the vehicle's collision shapes and a building, beyond its radius: the follower's tracking
error on a leg at full speed is a few centimetres, its overshoot after a rounded corner up to about half a metre."""
CORNER_FRACTIONS = (0.5, 0.25)
"""Pass radii tried at a corner, as fractions of the cell size, largest first."""
ROUTE_POINTS = 16
"""Leg ends in one ``route`` action (rows past the last repeat it); a longer route is flown in several actions."""


@dataclass(frozen=True)
class Route:
    """Leg ends of one flight and how each is passed.

    Attributes:
        points: (K, 2) world x, y of the leg ends, m; the vehicle starts at its own position, so ``points[0]`` is
            the first leg's end.
        pass_radius: (K,) m: the follower turns to the next point within this distance of a point; 0 stops there
            (always at the last).
        cells: (K,) flat grid cells of the leg ends.
    """

    points: np.ndarray
    pass_radius: np.ndarray
    cells: np.ndarray

    @property
    def legs(self) -> int:
        return len(self.points)

    def action(self, altitude: float) -> np.ndarray:
        """The ``route`` action (ROUTE_POINTS, 4) flying the first ROUTE_POINTS legs at ``altitude``: rows
        ``(x, y, z, pass radius)``, the last leg end repeated to fill it and stopped at."""
        k = min(self.legs, ROUTE_POINTS)
        rows = np.empty((ROUTE_POINTS, 4))
        rows[:k, :2], rows[:k, 2], rows[:k, 3] = self.points[:k], altitude, self.pass_radius[:k]
        rows[k - 1, 3] = 0.0
        rows[k:] = rows[k - 1]
        return rows


@dataclass(frozen=True, eq=False)
class Clearance:
    """The leg test of one map: blocked cell squares (and the map's edge) kept ``radius`` metres away."""

    frame: MapFrame
    blocked: np.ndarray
    """(H, W) bool: cells whose square a leg must keep ``radius`` away from."""
    radius: float

    @classmethod
    def for_map(cls, gmap: GridMap, vehicle_radius: float, margin: float = DEFAULT_MARGIN) -> Clearance:
        if not (vehicle_radius > 0 and margin >= 0):
            raise ValueError(f"vehicle_radius must be > 0 and margin >= 0, got {vehicle_radius} and {margin}")
        return cls(MapFrame.from_map(gmap), np.asarray(gmap.blocked, dtype=bool), vehicle_radius + margin)

    def centre(self, cell: int) -> tuple[float, float]:
        row, col = divmod(int(cell), self.frame.n_cols)
        return self.frame.cell_to_xy(row, col)

    def segment_clear(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Whether the segment a-b keeps ``radius`` from every blocked square and inside the map's edge."""
        (ax, ay), (bx, by) = a, b
        half_x, half_y = self.frame.half_extent
        r = self.radius
        if min(ax, bx) - r < -half_x or max(ax, bx) + r > half_x or min(ay, by) - r < -half_y \
                or max(ay, by) + r > half_y:
            return False
        x_lo, y_lo, x_hi, y_hi = self._near_squares(min(ax, bx) - r, min(ay, by) - r, max(ax, bx) + r,
                                                    max(ay, by) + r)
        if x_lo.size == 0:
            return True
        return bool((_segment_box_distance(ax, ay, bx, by, x_lo, y_lo, x_hi, y_hi) >= r).all())

    def triangle_clear(self, p: tuple[float, float], c: tuple[float, float], n: tuple[float, float]) -> bool:
        """Whether the triangle p-c-n keeps ``radius`` from every blocked square, given that its sides p-c and
        c-n already do (they lie on legs): its chord p-n clears and no blocked square lies inside it."""
        if not self.segment_clear(p, n):
            return False
        xs, ys = (p[0], c[0], n[0]), (p[1], c[1], n[1])
        x_lo, y_lo, x_hi, y_hi = self._near_squares(min(xs), min(ys), max(xs), max(ys))
        if x_lo.size == 0:
            return True
        inside = _in_triangle((x_lo + x_hi) / 2, (y_lo + y_hi) / 2, p, c, n)
        return not bool(inside.any())

    def _near_squares(self, x0: float, y0: float, x1: float, y1: float):
        """Bounds (x_lo, y_lo, x_hi, y_hi arrays) of the blocked squares that meet the box [x0, x1] x [y0, y1]."""
        frame, cs = self.frame, self.frame.cell_size
        half_x, half_y = frame.half_extent
        c0 = max(int(math.floor((x0 + half_x) / cs)), 0)
        c1 = min(int(math.floor((x1 + half_x) / cs)), frame.n_cols - 1)
        r0 = max(int(math.floor((half_y - y1) / cs)), 0)
        r1 = min(int(math.floor((half_y - y0) / cs)), frame.n_rows - 1)
        if c0 > c1 or r0 > r1:
            empty = np.empty(0)
            return empty, empty, empty, empty
        rows, cols = np.nonzero(self.blocked[r0:r1 + 1, c0:c1 + 1])
        rows, cols = rows + r0, cols + c0
        x_lo = cols * cs - half_x
        y_hi = half_y - rows * cs
        return x_lo, y_hi - cs, x_lo + cs, y_hi

    def leg_clear(self, start: int, end: int) -> bool:
        return self.segment_clear(self.centre(start), self.centre(end))


def _segment_box_distance(ax: float, ay: float, bx: float, by: float, x_lo: np.ndarray, y_lo: np.ndarray,
                          x_hi: np.ndarray, y_hi: np.ndarray) -> np.ndarray:
    """Distance from the segment a-b to each axis-aligned box; 0 where they meet.

    Two disjoint convex shapes in the plane are closest at a vertex of one of them, so the distance is the least
    of the segment's ends to the box and the box's corners to the segment; a crossing is found by clipping the
    segment to the box (Liang-Barsky)."""
    ends = np.minimum(_point_box_distance(ax, ay, x_lo, y_lo, x_hi, y_hi),
                      _point_box_distance(bx, by, x_lo, y_lo, x_hi, y_hi))
    corners = np.minimum.reduce([_point_segment_distance(x, y, ax, ay, bx, by)
                                 for x, y in ((x_lo, y_lo), (x_lo, y_hi), (x_hi, y_lo), (x_hi, y_hi))])
    distance = np.minimum(ends, corners)
    distance[_segment_crosses_box(ax, ay, bx, by, x_lo, y_lo, x_hi, y_hi)] = 0.0
    return distance


def _point_box_distance(x: float, y: float, x_lo, y_lo, x_hi, y_hi) -> np.ndarray:
    dx = np.maximum(np.maximum(x_lo - x, x - x_hi), 0.0)
    dy = np.maximum(np.maximum(y_lo - y, y - y_hi), 0.0)
    return np.hypot(dx, dy)


def _point_segment_distance(x, y, ax: float, ay: float, bx: float, by: float) -> np.ndarray:
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    t = np.zeros_like(x) if length2 == 0 else np.clip(((x - ax) * dx + (y - ay) * dy) / length2, 0.0, 1.0)
    return np.hypot(x - (ax + t * dx), y - (ay + t * dy))


def _segment_crosses_box(ax: float, ay: float, bx: float, by: float, x_lo, y_lo, x_hi, y_hi) -> np.ndarray:
    t0, t1 = np.zeros(len(x_lo)), np.ones(len(x_lo))
    for start, delta, lo, hi in ((ax, bx - ax, x_lo, x_hi), (ay, by - ay, y_lo, y_hi)):
        if delta == 0.0:
            outside = (start < lo) | (start > hi)
            t1 = np.where(outside, -1.0, t1)
            continue
        ta, tb = (lo - start) / delta, (hi - start) / delta
        t0 = np.maximum(t0, np.minimum(ta, tb))
        t1 = np.minimum(t1, np.maximum(ta, tb))
    return t0 <= t1


def _in_triangle(x: np.ndarray, y: np.ndarray, p, c, n) -> np.ndarray:
    def side(a, b):
        return (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])

    s1, s2, s3 = side(p, c), side(c, n), side(n, p)
    return ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))


def shorten(path: np.ndarray, clearance: Clearance) -> np.ndarray:
    """Indices into ``path`` (flat cells, consecutive cells 4-neighbours) of the leg ends: the fewest legs, then
    the shortest, whose straight legs between cell centres all clear. Always possible, since a leg between
    neighbouring free cells clears (it runs between two cell centres 1 cell apart, ``clearance`` < cell / 2)."""
    cells = np.asarray(path, dtype=np.int64).reshape(-1)
    n = len(cells)
    if n == 0:
        raise ValueError("shorten needs a path of at least one cell")
    centres = [clearance.centre(c) for c in cells]
    legs = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
    length = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    legs[0], length[0] = 0, 0.0
    for j in range(1, n):
        for i in range(j):
            if legs[i] + 1 > legs[j] or not clearance.segment_clear(centres[i], centres[j]):
                continue
            total = length[i] + math.dist(centres[i], centres[j])
            if legs[i] + 1 < legs[j] or total < length[j]:
                legs[j], length[j], parent[j] = legs[i] + 1, total, i
        if parent[j] < 0:
            raise ValueError(f"cell {int(cells[j])} of the path cannot be reached by a clear leg: not a path of "
                             f"neighbouring free cells, or clearance {clearance.radius:g} m too wide")
    ends = [n - 1]
    while ends[-1] != 0:
        ends.append(int(parent[ends[-1]]))
    return np.array(ends[::-1][1:], dtype=np.int64)


def turns(path: np.ndarray) -> np.ndarray:
    """Indices into ``path`` (flat cells, consecutive cells 4-neighbours; repeats allowed) of the leg ends that keep
    every turn: each cell where the path changes direction, and its last cell. The legs are straight runs of
    neighbouring free cells, so they clear as :func:`shorten`'s shortest legs do."""
    cells = np.asarray(path, dtype=np.int64).reshape(-1)
    if len(cells) < 2:
        raise ValueError(f"a path of at least two cells has turns, got {len(cells)}")
    steps = np.diff(cells)
    bends = np.flatnonzero(steps[1:] != steps[:-1]) + 1
    return np.append(bends, len(cells) - 1).astype(np.int64)


def corner_radius(clearance: Clearance, before: tuple[float, float], corner: tuple[float, float],
                  after: tuple[float, float], fractions: tuple[float, ...] = CORNER_FRACTIONS) -> float:
    """The pass radius at ``corner`` (reached from ``before``, left toward ``after``): see the module docstring."""
    cs = clearance.frame.cell_size
    into = math.dist(before, corner)
    out = math.dist(corner, after)
    if into == 0 or out == 0:
        return 0.0
    # A reversal is stopped at: a pass radius would turn back before the corner's cell is reached.
    cosine = ((corner[0] - before[0]) * (after[0] - corner[0]) + (corner[1] - before[1]) * (after[1] - corner[1]))
    if cosine <= -0.999 * into * out:
        return 0.0
    for fraction in fractions:
        radius = min(fraction * cs, into / 2, out / 2)
        if radius <= 0:
            break
        t = radius / into
        p = (corner[0] + (before[0] - corner[0]) * t, corner[1] + (before[1] - corner[1]) * t)
        if clearance.triangle_clear(p, corner, after):
            return radius
    return 0.0


FOLLOW_CORNER_FRACTIONS = (0.25,)
"""Pass radii of a followed path's corners: a quarter cell, so the vehicle still enters each corner's cell."""


def plan_route(path: np.ndarray, clearance: Clearance, start_xy: tuple[float, float] | None = None, *,
               follow: bool = False) -> Route:
    """The route along ``path`` (flat cells, from the vehicle's cell to the goal): shortened into legs, with the
    corners' pass radii. ``start_xy`` is where the vehicle is (default its cell's centre); the first corner is
    rounded from there. ``follow`` keeps every turn of the path (:func:`turns`) instead of shortening it: a
    coverage path, whose every cell is there to be seen, is flown through each of its cells, rounding its corners
    within a quarter cell and stopping where it doubles back."""
    cells = np.asarray(path, dtype=np.int64).reshape(-1)
    if len(cells) < 2:
        raise ValueError(f"a route needs a path of at least two cells, got {len(cells)}")
    ends = cells[turns(cells) if follow else shorten(cells, clearance)]
    fractions = FOLLOW_CORNER_FRACTIONS if follow else CORNER_FRACTIONS
    points = np.array([clearance.centre(c) for c in ends], dtype=np.float64)
    radius = np.zeros(len(points))
    previous = start_xy if start_xy is not None else clearance.centre(cells[0])
    for k in range(len(points) - 1):
        corner = (float(points[k, 0]), float(points[k, 1]))
        radius[k] = corner_radius(clearance, previous, corner, (float(points[k + 1, 0]), float(points[k + 1, 1])),
                                  fractions)
        previous = corner
    return Route(points, radius, ends)


def route_points(route: np.ndarray) -> np.ndarray:
    """The rows of a route action that the vehicle flies: each row equal (x, y, z) to the one before is dropped
    (a route shorter than ROUTE_POINTS repeats its last row)."""
    keep = np.ones(len(route), dtype=bool)
    keep[1:] = np.abs(np.diff(route[:, :3], axis=0)).max(axis=1) > 0.0
    return route[keep]


def route_length(start: np.ndarray, points: np.ndarray) -> float:
    """Metres along the legs from ``start`` (x, y, z) through the ``points`` rows' (x, y, z) in turn."""
    return float(np.linalg.norm(np.diff(np.vstack([start, points[:, :3]]), axis=0), axis=1).sum())


def vehicle_radius(model: mujoco.MjModel, body_id: int) -> float:
    """Horizontal radius of the airframe's collision shapes about its centre, m, at any heading: the farthest
    corner of their bounding boxes in the body frame (``model.geom_aabb``, MuJoCo's local boxes)."""
    radius = 0.0
    for geom in np.flatnonzero((model.geom_bodyid == body_id) & ((model.geom_contype | model.geom_conaffinity) > 0)):
        centre, half = model.geom_aabb[geom, :3], model.geom_aabb[geom, 3:]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[geom])
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half + centre
        body = corners @ rot.reshape(3, 3).T + model.geom_pos[geom]
        radius = max(radius, float(np.hypot(body[:, 0], body[:, 1]).max()))
    if radius <= 0:
        raise ValueError(f"body {body_id} has no collision geoms")
    return radius
