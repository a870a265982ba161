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

from hrgl_bench.maps.gridmap import LINE_OF_SIGHT_RULES, GridMap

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


# A walk's key packs its steps (2 bits each, after a leading 1) into an int64: up to this many steps.
_MAX_KEY_STEPS = 30


@numba.njit(cache=True)
def _ray_prefixes(height: int, width: int, half: int) -> tuple[np.ndarray, np.ndarray]:
    """For every offset (dr, dc) to a cell of the map, the footprint cells uavSim's walk enters, in order,
    until it leaves the footprint or arrives: ``(2H-1, 2W-1, 2*half)`` footprint indices, -1 after the end,
    and a key per offset that is equal for equal walks (when ``2*half <= _MAX_KEY_STEPS``)."""
    side = 2 * half + 1
    out = np.full((2 * height - 1, 2 * width - 1, 2 * half), -1, dtype=np.int32)
    keys = np.zeros((2 * height - 1, 2 * width - 1), dtype=np.int64)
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
            key = np.int64(1)
            for s in range(2 * half):
                if x == dc and y == dr:
                    break
                if 2 * error - y_dist > x_dist - 2 * error:
                    error += y_dist
                    x += x_step
                    key = key * 4 + (2 if x_step > 0 else 3)
                else:
                    error += x_dist
                    y += y_step
                    key = key * 4 + (0 if y_step > 0 else 1)
                if abs(x) > half or abs(y) > half:
                    break
                out[i, j, s] = (y + half) * side + (x + half)
            keys[i, j] = key
    return out, keys


@numba.njit(cache=True)
def _walk(obstacle, visible, p, r, c, half, side, prefix) -> None:
    for s in range(prefix.shape[0]):
        f = prefix[s]
        if f < 0 or obstacle[r + f // side - half, c + f % side - half]:
            return
        visible[p, f] = True


@numba.njit(cache=True)
def _walk_runs(obstacle, visible, walked, p, r, c, half, side, prefixes, ptr, start, ids, line, lo, span) -> None:
    """Walk, once per cell ``p``, every distinct walk of offset line ``line`` (a row of the offset table for the
    top and bottom borders, a column for the left and right ones) whose run overlaps ``lo .. lo + span - 1``."""
    for k in range(ptr[line], ptr[line + 1]):
        end = start[k + 1] - 1 if k + 1 < ptr[line + 1] else 2 * span - 2
        if end < lo or start[k] > lo + span - 1:
            continue
        q = ids[k]
        if walked[q] != p:
            walked[q] = p
            _walk(obstacle, visible, p, r, c, half, side, prefixes[q])


@numba.njit(cache=True)
def _uavsim_table(obstacle: np.ndarray, half: int, prefixes: np.ndarray, row_ptr: np.ndarray,
                  row_start: np.ndarray, row_id: np.ndarray, col_ptr: np.ndarray, col_start: np.ndarray,
                  col_id: np.ndarray) -> np.ndarray:
    """Runs of equal walks along each row (``row_*``) and column (``col_*``) of the offset table let each cell
    visit every distinct walk toward a border once, instead of one walk per border cell."""
    height, width = obstacle.shape
    side = 2 * half + 1
    visible = np.zeros((height * width, side * side), dtype=np.bool_)
    walked = np.full(prefixes.shape[0], -1, dtype=np.int64)
    for r in range(height):
        for c in range(width):
            p = r * width + c
            if not obstacle[r, c]:
                visible[p, half * side + half] = True
            # Top and bottom border rows: offset rows i, columns j0..j0 + width - 1.
            j0 = width - 1 - c
            for i in (height - 1 - r, 2 * height - 2 - r):
                _walk_runs(obstacle, visible, walked, p, r, c, half, side, prefixes, row_ptr, row_start, row_id,
                           i, j0, width)
            # Left and right border columns: offset columns j, rows i0..i0 + height - 1.
            i0 = height - 1 - r
            for j in (width - 1 - c, 2 * width - 2 - c):
                _walk_runs(obstacle, visible, walked, p, r, c, half, side, prefixes, col_ptr, col_start, col_id,
                           j, i0, height)
    return visible


def _runs(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run-length encoding of each row of ``ids``: CSR pointers, run starts (column) and run values."""
    change = np.ones(ids.shape, dtype=bool)
    change[:, 1:] = ids[:, 1:] != ids[:, :-1]
    rows, starts = np.nonzero(change)
    ptr = np.zeros(ids.shape[0] + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=ids.shape[0]), out=ptr[1:])
    return ptr, starts.astype(np.int64), ids[rows, starts].astype(np.int64)


def uavsim_visibility_table(obstacle: np.ndarray, half_size: int) -> np.ndarray:
    """:func:`visibility_table` by uavSim's shadowing rule (see the module docstring)."""
    h, w = obstacle.shape
    if half_size == 0:
        return ~obstacle.reshape(-1, 1)
    paths, keys = _ray_prefixes(h, w, half_size)
    paths = paths.reshape(-1, 2 * half_size)
    if 2 * half_size <= _MAX_KEY_STEPS:
        _, first, ids = np.unique(keys.reshape(-1), return_index=True, return_inverse=True)
        prefixes = paths[first]
    else:
        prefixes, ids = np.unique(paths, axis=0, return_inverse=True)
    ids = ids.reshape(2 * h - 1, 2 * w - 1)
    table = _uavsim_table(np.ascontiguousarray(obstacle, dtype=np.bool_), half_size,
                          np.ascontiguousarray(prefixes, dtype=np.int32), *_runs(ids), *_runs(ids.T))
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
    reach = gmap.reachable()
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
