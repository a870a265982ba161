"""The quadrotor's downward camera: its footprint on the grid and its line of sight by MuJoCo ray casting.

Footprint
---------
The camera hangs in a gimbal that keeps it pointing straight down and aligned with the map (north up), so
the vehicle's roll, pitch and yaw never tilt or turn the picture. Its field of view is a square of half-angle
``theta``; from a height ``z`` above the ground it sees a square of half-width ``w = z tan(theta)``. A map cell
is in the footprint when its centre lies within ``w`` (per axis) of the centre of the cell below the vehicle:
``rings(z) = floor(w / cell_size)`` rings of cells around that cell, a ``(2 rings + 1)^2`` square.

:meth:`CameraModel.matching_grid` picks ``theta`` so that at the nominal altitude ``w = (r + 0.5) cell_size``,
which makes the footprint exactly the grid's ``(2r+1)^2`` square, and keeps it so for any height within
``r / (r + 0.5)`` to ``(r + 1) / (r + 0.5)`` of the nominal one (80 % to 120 % for r = 2): the centimetre
altitude wobble of a real flight never flickers a ring in or out. Measuring from the centre of the vehicle's
cell rather than from the vehicle itself is the grid's own quantisation; it makes coverage independent of
where in its cell the vehicle happens to be.

Line of sight
-------------
A footprint cell is seen when the straight ray from the camera (at the vehicle's centre of mass, where it
really is) to the centre of that cell on the ground reaches the ground: :func:`mujoco.mj_multiRay` casts all
rays of a view in one call against the scene's geoms of group ``GROUP_SOLID`` only (the ground and the obstacle
boxes), so the translucent no-fly volumes, the ground markings and the vehicle's own shapes never block a
view. Only the footprint's still-uncovered targets are cast: nothing else can change the coverage.

The grid lets a sight line touch an obstacle's corner (it only blocks when it passes through a cell's
interior). In the scene a ray through a corner hits the box's edge, and one a few millimetres to the side of
it clips the box, so a ray that hits a box is checked in plan view: if it runs no deeper than
``corner_tolerance`` past that box's corner it only grazed it, and MuJoCo casts it on from just beyond the box.
With the default tolerance (3 % of a cell, above the 0.25 m arrival tolerance at 10 m cells) the ray-cast view
from anywhere within the arrival tolerance of a cell centre equals the grid's table on every shipped map.

Where it can differ from the grid
---------------------------------
* Sight is three-dimensional: a building lower than the camera blocks only the rays that pass below its roof.
  The default nominal altitude (4 m) is below the lowest roof of every shipped map (5 m), so there every
  building on the way blocks, as on the grid; above a roof (``waypoint`` mode can climb) views reach over it.
* Rays start where the vehicle is, not at its cell's centre: from the edge of a cell, where the vehicle enters
  it, a sight line past a building's corner can open or close. Along a straight wall the two agree wherever
  the vehicle is in its cell.
* A sight line may cut up to ``corner_tolerance`` into a building's corner unblocked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hrgl_bench.envs.coverage import CoverageTracker
from hrgl_bench.envs.quadrotor.scene import GROUP_SOLID, MapFrame
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.visibility import footprint_offsets

SIGHT_GEOMGROUP = np.array([int(g == GROUP_SOLID) for g in range(mujoco.mjNGROUP)], dtype=np.uint8)
"""``geomgroup`` flags of the rays: only the ground and the obstacle boxes stop them."""

RAY_END_TOLERANCE = 1e-4
"""A hit at less than ``1 - tol`` of the way to the target point is a blocker; the ground itself is hit at 1."""

MAX_GRAZES = 4
"""Boxes one ray may graze before it counts as blocked (a sight line touches at most two corners per cell)."""

GRAZE_STEP = 1e-6
"""Fraction of a ray skipped past a grazed box, so the next cast does not start on its surface."""


@dataclass(frozen=True)
class CameraModel:
    """A nadir camera with a square field of view of half-angle ``half_fov`` (rad) over cells of ``cell_size``."""

    cell_size: float
    half_fov: float

    def __post_init__(self) -> None:
        if not (self.cell_size > 0 and 0 < self.half_fov < math.pi / 2):
            raise ValueError(f"CameraModel needs cell_size > 0 and 0 < half_fov < pi/2, got {self}")

    @classmethod
    def matching_grid(cls, cell_size: float, sensor_half_size: int, altitude: float) -> CameraModel:
        """The camera whose footprint at ``altitude`` is the grid's ``(2r+1)^2`` square, ``r = sensor_half_size``."""
        if altitude <= 0:
            raise ValueError(f"the nominal altitude must be positive, got {altitude}")
        return cls(cell_size, math.atan((sensor_half_size + 0.5) * cell_size / altitude))

    @classmethod
    def from_fov(cls, cell_size: float, fov_degrees: float) -> CameraModel:
        """A camera of full field of view ``fov_degrees`` (each side of the square)."""
        return cls(cell_size, math.radians(fov_degrees) / 2.0)

    @property
    def fov_degrees(self) -> float:
        return math.degrees(2.0 * self.half_fov)

    def half_width(self, height: float) -> float:
        """Half-width of the ground footprint from ``height`` metres above the ground, m."""
        return max(height, 0.0) * math.tan(self.half_fov)

    def rings(self, height: float) -> int:
        """Rings of cells around the vehicle's cell that the footprint holds at ``height``."""
        return int(math.floor(self.half_width(height) / self.cell_size))

    def rings_scale(self) -> float:
        """``rings(z) = floor(z * rings_scale())``: the hot path's multiplier."""
        return math.tan(self.half_fov) / self.cell_size


class CameraSensor:
    """Casts the camera's view in one MuJoCo scene and records what it sees in a :class:`CoverageTracker`.

    ``model``/``data`` are the scene's; ``body`` is the vehicle body whose geoms rays ignore. ``max_rings``
    bounds the footprint (views from higher up are clipped to it) and sizes the ray buffers once.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, gmap: GridMap, frame: MapFrame,
                 camera: CameraModel, max_rings: int, body: int = -1, corner_tolerance: float = 0.0):
        if max_rings < 0 or corner_tolerance < 0:
            raise ValueError(f"max_rings and corner_tolerance must be >= 0, got {max_rings}, {corner_tolerance}")
        self.corner_tolerance = corner_tolerance
        self.model, self.data = model, data
        self.camera = camera
        self.max_rings = max_rings
        self.body = body
        self._height, self._width = gmap.shape
        self._frame = frame
        self._offsets = tuple(footprint_offsets(k) for k in range(max_rings + 1))
        self._obstacle = gmap.obstacle
        size = (2 * max_rings + 1) ** 2
        self._vec = np.zeros((size, 3))
        self._geomid = np.zeros(size, dtype=np.int32)
        self._dist = np.zeros(size)
        self._found = np.zeros(1, dtype=np.int32)
        self.rays_cast = 0

    def footprint(self, row: int, col: int, rings: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows and cols of the map cells in the ``rings`` footprint around cell ``(row, col)``."""
        offsets = self._offsets[min(max(rings, 0), self.max_rings)]
        rows, cols = offsets[:, 0] + row, offsets[:, 1] + col
        inside = (rows >= 0) & (rows < self._height) & (cols >= 0) & (cols < self._width)
        return rows[inside], cols[inside]

    def line_of_sight(self, origin: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Whether the ray from ``origin`` (world x, y, z) to each cell's ground centre reaches the ground."""
        n = len(rows)
        if n == 0:
            return np.zeros(0, dtype=bool)
        origin = np.asarray(origin, dtype=np.float64)
        xs, ys = self._frame.cell_to_xy(rows, cols)
        vec = self._vec[:n]
        vec[:, 0] = xs - origin[0]
        vec[:, 1] = ys - origin[1]
        vec[:, 2] = -origin[2]
        dist, geomid = self._dist[:n], self._geomid[:n]
        # vec is not normalised, so dist is the fraction of the way to the target point (1 = the ground there).
        mujoco.mj_multiRay(self.model, self.data, origin, vec.reshape(-1), SIGHT_GEOMGROUP, 1, self.body,
                           geomid, dist, None, n, mujoco.mjMAXVAL)
        self.rays_cast += n
        blocked = (dist >= 0) & (dist < 1.0 - RAY_END_TOLERANCE)
        for i in np.flatnonzero(blocked).tolist():
            blocked[i] = self._blocked_beyond_grazes(origin, vec[i].copy(), int(geomid[i]), float(dist[i]))
        return ~blocked

    def _blocked_beyond_grazes(self, origin: np.ndarray, vec: np.ndarray, geom: int, hit: float) -> bool:
        """Follow a ray whose first hit is ``geom`` at fraction ``hit``: blocked unless every box it meets is
        only grazed.

        A ray that passes no deeper than ``corner_tolerance`` past a box's corner (in plan view) is the grid's
        "touching a corner does not block"; it is cast on from just beyond that box, with MuJoCo again.
        """
        point = origin.copy()
        for _ in range(MAX_GRAZES):
            if geom < 0:
                return False
            if self.model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_BOX:
                return True
            centre, half = self.data.geom_xpos[geom], self.model.geom_size[geom]
            if _chord(point, vec, centre, half, self.corner_tolerance) is not None:
                return True
            # A ray that only touches an edge has no chord through the box: it leaves where it hit.
            span = _chord(point, vec, centre, half, 0.0)
            leave = max(hit, span[1] if span is not None else hit)
            if leave >= 1.0 - RAY_END_TOLERANCE:
                return False
            # Restart just past the grazed box, still aimed at the same ground point; a restart inside a
            # neighbouring box hits that box's far face, whose chord test then blocks the ray.
            point = point + (leave + GRAZE_STEP) * vec
            vec = vec * (1.0 - leave - GRAZE_STEP)
            found = self._found
            hit = mujoco.mj_ray(self.model, self.data, point, vec, SIGHT_GEOMGROUP, 1, self.body, found)
            self.rays_cast += 1
            if hit < 0 or hit >= 1.0 - RAY_END_TOLERANCE:
                return False
            geom = int(found[0])
        return True

    def visible_mask(self, origin: np.ndarray, row: int, col: int, rings: int) -> np.ndarray:
        """``(H, W)`` bool of the cells seen from ``origin`` over cell ``(row, col)``, targets or not: the
        readable reference (obstacle cells are never seen, as on the grid)."""
        rows, cols = self.footprint(row, col, rings)
        free = ~self._obstacle[rows, cols]
        rows, cols = rows[free], cols[free]
        mask = np.zeros((self._height, self._width), dtype=bool)
        seen = self.line_of_sight(origin, rows, cols)
        mask[rows[seen], cols[seen]] = True
        return mask

    def cover(self, coverage: CoverageTracker, origin: np.ndarray, row: int, col: int, rings: int,
              step: int, env: int = 0) -> int:
        """Cover the uncovered targets of ``env`` seen from ``origin`` over cell ``(row, col)``; returns how
        many were newly covered. ``step`` is the action count recorded for coverage milestones."""
        rows, cols = self.footprint(row, col, rings)
        padded = coverage.layout.to_padded(rows, cols)
        pending = coverage.uncovered[env, padded]
        if not pending.any():
            return 0
        padded = padded[pending]
        seen = self.line_of_sight(origin, rows[pending], cols[pending])
        if not seen.any():
            return 0
        return coverage.apply_view_one(env, padded[seen], step)


def _chord(origin: np.ndarray, vec: np.ndarray, centre: np.ndarray, half: np.ndarray,
           shrink: float) -> tuple[float, float] | None:
    """The ``(enter, leave)`` fractions of the ray ``origin + t vec``, ``0 <= t <= 1``, inside the upright box
    (``centre``, half sizes ``half``) made ``shrink`` narrower on every side in plan view; None if it misses."""
    enter, leave = 0.0, 1.0
    for axis, margin in ((0, shrink), (1, shrink), (2, 0.0)):
        o, v = float(origin[axis]), float(vec[axis])
        lo = float(centre[axis]) - max(float(half[axis]) - margin, 0.0)
        hi = float(centre[axis]) + max(float(half[axis]) - margin, 0.0)
        if abs(v) < 1e-12:
            if not lo < o < hi:
                return None
            continue
        a, b = (lo - o) / v, (hi - o) / v
        enter, leave = max(enter, min(a, b)), min(leave, max(a, b))
    return (enter, leave) if leave - enter > 1e-9 else None
