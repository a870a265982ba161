"""Sensor footprint and line of sight, precomputed once per map.

A cell inside the square footprint of half-size ``r`` around the UAV is seen when the straight segment
between the two cell centres passes through the interior of no obstacle cell other than its two ends.
Touching an obstacle's corner does not block, so a segment may pass between two diagonal obstacles.
NFZs do not block sight. Obstacle cells themselves are never reported as seen (they hold no targets).

Because the cells a segment crosses depend only on the offset between its ends, the crossing sets are
computed once per footprint size (:func:`blocker_offsets`) and then applied to a map's obstacle layer.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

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


def visibility_table(obstacle: np.ndarray, half_size: int) -> np.ndarray:
    """``(H*W, F)`` bool: from each cell, which footprint offsets are in the map, unobstructed and free."""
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


def visible_mask(gmap: GridMap, row: int, col: int, half_size: int = 2) -> np.ndarray:
    """``(H, W)`` bool of the cells seen from (row, col); a readable reference for tests and tools."""
    table = cached_visibility(gmap, half_size)
    h, w = gmap.shape
    mask = np.zeros((h, w), dtype=bool)
    for (dr, dc), ok in zip(footprint_offsets(half_size), table[row * w + col], strict=True):
        if ok:
            mask[row + dr, col + dc] = True
    return mask


def cached_visibility(gmap: GridMap, half_size: int) -> np.ndarray:
    key = ("visibility", half_size)
    if key not in gmap._cache:
        gmap._cache[key] = visibility_table(gmap.obstacle, half_size)
    return gmap._cache[key]


def seeable_cells(gmap: GridMap, half_size: int = 2) -> np.ndarray:
    """``(H, W)`` bool of the cells that some cell reachable from a landing zone can see."""
    h, w = gmap.shape
    table = cached_visibility(gmap, half_size)
    offsets = footprint_offsets(half_size)
    reach = np.flatnonzero(gmap.reachable())
    rows, cols = np.divmod(reach, w)
    seen = np.zeros((h, w), dtype=bool)
    for k, (dr, dc) in enumerate(offsets):
        ok = table[reach, k]
        seen[rows[ok] + dr, cols[ok] + dc] = True
    return seen
