"""uavSim's shadowing rule (``line_of_sight = "uavsim"``; see :mod:`hrgl_bench.maps.visibility`): its ray walks,
compiled with numba (numba compiles them on first use, so maps with the default rule pay only its import)."""

from __future__ import annotations

import numba
import numpy as np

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
    """:func:`~hrgl_bench.maps.visibility.visibility_table` by uavSim's shadowing rule."""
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
