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

import numpy as np

from hrgl_bench.maps.graph import reachable_cells
from hrgl_bench.maps.gridmap import LINE_OF_SIGHT_RULES, GridMap
from hrgl_bench.maps.uavsim_rays import uavsim_visibility_table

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
    # Padding with obstacles makes an offset that leaves the map read as blocked, so no bounds test is needed,
    # and each offset's obstacle layer is one shifted (H, W) slice instead of a gather over every cell.
    padded = np.pad(obstacle, half_size, constant_values=True)

    def obstacle_at(dr: int, dc: int) -> np.ndarray:
        return padded[half_size + dr:half_size + dr + h, half_size + dc:half_size + dc + w]

    blocked = np.empty((len(offsets), h, w), dtype=bool)
    for k, ((dr, dc), blockers) in enumerate(zip(offsets, blocker_offsets(half_size), strict=True)):
        np.copyto(blocked[k], obstacle_at(dr, dc))
        for br, bc in blockers:
            blocked[k] |= obstacle_at(br, bc)
    return np.ascontiguousarray(~blocked.reshape(len(offsets), h * w).T)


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
    return gmap.memo(("visibility", half_size, rule), lambda: visibility_table(gmap.obstacle, half_size, rule))


def seeable_cells(gmap: GridMap, half_size: int = 2, rule: str = "segment") -> np.ndarray:
    """``(H, W)`` bool of the cells that some cell reachable from a landing zone can see."""
    h, w = gmap.shape
    table = cached_visibility(gmap, half_size, rule)
    reach = reachable_cells(gmap)
    seen = np.zeros((h, w), dtype=bool)
    for k, (dr, dc) in enumerate(footprint_offsets(half_size)):
        # Cell (r, c) sees (r + dr, c + dc): shift its column of the table by the offset as one slice. The
        # table never marks a cell off the map as seen, so the rows and columns the shift drops hold nothing.
        sees = table[:, k].reshape(h, w) & reach
        seen[_shifted(h, dr), _shifted(w, dc)] |= sees[_shifted(h, -dr), _shifted(w, -dc)]
    return seen


def _shifted(length: int, delta: int) -> slice:
    """The positions ``i + delta`` for the ``i`` in ``0 .. length - 1`` that keep it on the axis."""
    return slice(max(delta, 0), length + min(delta, 0))
