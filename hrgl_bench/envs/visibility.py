"""Sensor footprint and line of sight, precomputed once per map.

Two rules (``TaskConfig.line_of_sight``):

``"segment"`` (the default) -- a cell inside the square footprint of half-size ``r`` around the UAV is seen
when the straight segment between the two cell centres passes through the interior of no obstacle cell
other than its two ends.
Touching an obstacle's corner does not block, so a segment may pass between two diagonal obstacles.
NFZs do not block sight. Obstacle cells themselves are never reported as seen (they hold no targets).

Because the cells a segment crosses depend only on the offset between its ends, the crossing sets are
computed once per footprint size (:func:`blocker_offsets`) and then applied to a map's obstacle layer.

``"uavsim"`` -- uavSim's shadowing, so an imported uavSim map is scored as uavSim scores it: from the UAV's
cell a ray is traced to every cell on the map's border by uavSim's integer line walk (each step moves one
cell either horizontally or vertically, horizontally when ``2e - dy > dx - 2e`` for the running error ``e``,
started at ``dx - dy`` with ``dx = |x1 - x0|`` and ``dy = |y1 - y0|``); a ray marks the cells it enters
until the first obstacle, which stops it. A footprint cell is seen when some ray marks it (the UAV's own
cell always is) and it is not an obstacle. Since the rays run to the border, the seen set depends on where
the UAV is on the map, not only on the offsets; the rule is exact for any rectangle (uavSim only has
squares). Compared with the segment rule it sees past one obstacle along knight-move rays and is blocked by
obstacles a segment only touches at a corner. (Some forks of uavSim also return early from rays cast from
an obstacle cell; uavSim's own code does not, and neither does this.)
"""

from __future__ import annotations

from functools import lru_cache

import numba
import numpy as np

from hrgl_bench.envs.config import LINE_OF_SIGHT_RULES
from hrgl_bench.envs.gridmap import GridMap

_EPS = 1e-9


def footprint_offsets(half_size: int) -> np.ndarray:
    """``(F, 2)`` (drow, dcol) offsets of the square footprint, row-major."""
    span = np.arange(-half_size, half_size + 1)
    dr, dc = np.meshgrid(span, span, indexing="ij")
    return np.stack([dr.ravel(), dc.ravel()], axis=1)


def _segment_crosses_cell(dr: float, dc: float, cr: int, cc: int) -> bool:
    """Does the segment (0,0)->(dr,dc) pass through the open unit square centred on (cr, cc)?"""
    t0, t1 = 0.0, 1.0
    for start, delta, centre in ((0.0, dr, cr), (0.0, dc, cc)):
        lo, hi = centre - 0.5 + _EPS, centre + 0.5 - _EPS
        if abs(delta) < _EPS:
            if not lo < start < hi:
                return False
            continue
        a, b = (lo - start) / delta, (hi - start) / delta
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return t1 - t0 > _EPS


@lru_cache(maxsize=16)
def blocker_offsets(half_size: int) -> tuple[tuple[tuple[int, int], ...], ...]:
    """For each footprint offset, the offsets of the cells strictly between it and the centre."""
    result = []
    for dr, dc in footprint_offsets(half_size):
        cells = []
        for cr in range(min(0, dr), max(0, dr) + 1):
            for cc in range(min(0, dc), max(0, dc) + 1):
                if (cr, cc) in ((0, 0), (dr, dc)):
                    continue
                if _segment_crosses_cell(float(dr), float(dc), cr, cc):
                    cells.append((cr, cc))
        result.append(tuple(cells))
    return tuple(result)


def visibility_table(obstacle: np.ndarray, half_size: int, rule: str = "segment") -> np.ndarray:
    """``(H*W, F)`` bool: from each cell, which footprint offsets are in the map, unobstructed and free."""
    if rule == "uavsim":
        return uavsim_visibility_table(obstacle, half_size)
    if rule != "segment":
        raise ValueError(f"line_of_sight must be one of {', '.join(LINE_OF_SIGHT_RULES)}, got {rule!r}")
    h, w = obstacle.shape
    offsets = footprint_offsets(half_size)
    rows, cols = np.divmod(np.arange(h * w), w)
    padded = np.pad(obstacle, half_size, constant_values=True)

    def obstacle_at(dr: int, dc: int) -> np.ndarray:
        return padded[rows + dr + half_size, cols + dc + half_size]

    visible = np.empty((h * w, len(offsets)), dtype=bool)
    for k, ((dr, dc), blockers) in enumerate(zip(offsets, blocker_offsets(half_size), strict=True)):
        tr, tc = rows + dr, cols + dc
        ok = (tr >= 0) & (tr < h) & (tc >= 0) & (tc < w)
        ok &= ~obstacle_at(dr, dc)
        for br, bc in blockers:
            ok &= ~obstacle_at(br, bc)
        visible[:, k] = ok
    return visible


@numba.njit(cache=True)
def _ray_prefixes(height: int, width: int, half: int) -> np.ndarray:
    """For every offset (dr, dc) to a cell of the map, the footprint cells uavSim's walk enters, in order,
    until it leaves the footprint or arrives: ``(2H-1, 2W-1, 2*half)`` footprint indices, -1 after the end."""
    side = 2 * half + 1
    out = np.full((2 * height - 1, 2 * width - 1, 2 * half), -1, dtype=np.int32)
    for i in range(2 * height - 1):
        dr = i - (height - 1)
        for j in range(2 * width - 1):
            dc = j - (width - 1)
            # uavSim's variables: x is the column, y the row; the walk goes from (0, 0) to (dc, dr).
            x_dist, y_dist = abs(dc), -abs(dr)
            x_step = 1 if dc > 0 else -1
            y_step = 1 if dr > 0 else -1
            error = x_dist + y_dist
            x, y = 0, 0
            for s in range(2 * half):
                if x == dc and y == dr:
                    break
                if 2 * error - y_dist > x_dist - 2 * error:
                    error += y_dist
                    x += x_step
                else:
                    error += x_dist
                    y += y_step
                if abs(x) > half or abs(y) > half:
                    break
                out[i, j, s] = (y + half) * side + (x + half)
    return out


@numba.njit(cache=True)
def _uavsim_table(obstacle: np.ndarray, half: int, prefix_id: np.ndarray, prefixes: np.ndarray) -> np.ndarray:
    height, width = obstacle.shape
    side = 2 * half + 1
    visible = np.zeros((height * width, side * side), dtype=np.bool_)
    walked = np.full(prefixes.shape[0], -1, dtype=np.int64)
    border = 2 * (height + width)
    for r in range(height):
        for c in range(width):
            p = r * width + c
            if not obstacle[r, c]:
                visible[p, half * side + half] = True
            for t in range(border):
                if t < width:
                    tr, tc = 0, t
                elif t < 2 * width:
                    tr, tc = height - 1, t - width
                elif t < 2 * width + height:
                    tr, tc = t - 2 * width, 0
                else:
                    tr, tc = t - 2 * width - height, width - 1
                k = prefix_id[tr - r + height - 1, tc - c + width - 1]
                if walked[k] == p:  # an identical walk inside the footprint was already traced from here
                    continue
                walked[k] = p
                for s in range(prefixes.shape[1]):
                    f = prefixes[k, s]
                    if f < 0:
                        break
                    if obstacle[r + f // side - half, c + f % side - half]:
                        break
                    visible[p, f] = True
    return visible


def uavsim_visibility_table(obstacle: np.ndarray, half_size: int) -> np.ndarray:
    """:func:`visibility_table` by uavSim's shadowing rule (see the module docstring)."""
    h, w = obstacle.shape
    if half_size == 0:
        return ~obstacle.reshape(-1, 1)
    paths = _ray_prefixes(h, w, half_size).reshape(-1, 2 * half_size)
    # Many offsets share one walk inside the footprint; tracing each distinct walk once per cell is what
    # keeps this fast on big maps.
    prefixes, prefix_id = np.unique(paths, axis=0, return_inverse=True)
    table = _uavsim_table(np.ascontiguousarray(obstacle, dtype=np.bool_), half_size,
                          prefix_id.reshape(2 * h - 1, 2 * w - 1).astype(np.int64), prefixes.astype(np.int32))
    return table


def visible_mask(gmap: GridMap, row: int, col: int, half_size: int = 2, rule: str = "segment") -> np.ndarray:
    """``(H, W)`` bool of the cells seen from (row, col); a readable reference for tests and tools."""
    table = cached_visibility(gmap, half_size, rule)
    h, w = gmap.shape
    mask = np.zeros((h, w), dtype=bool)
    for (dr, dc), ok in zip(footprint_offsets(half_size), table[row * w + col], strict=True):
        if ok:
            mask[row + dr, col + dc] = True
    return mask


def cached_visibility(gmap: GridMap, half_size: int, rule: str = "segment") -> np.ndarray:
    key = ("visibility", half_size, rule)
    if key not in gmap._cache:
        gmap._cache[key] = visibility_table(gmap.obstacle, half_size, rule)
    return gmap._cache[key]


def seeable_cells(gmap: GridMap, half_size: int = 2, rule: str = "segment") -> np.ndarray:
    """``(H, W)`` bool of the cells that some cell reachable from a landing zone can see."""
    h, w = gmap.shape
    table = cached_visibility(gmap, half_size, rule)
    offsets = footprint_offsets(half_size)
    reach = np.flatnonzero(gmap.reachable())
    rows, cols = np.divmod(reach, w)
    seen = np.zeros((h, w), dtype=bool)
    for k, (dr, dc) in enumerate(offsets):
        ok = table[reach, k]
        seen[rows[ok] + dr, cols[ok] + dc] = True
    return seen
