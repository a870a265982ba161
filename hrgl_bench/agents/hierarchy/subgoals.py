"""The high level's action space: one subgoal per cell of the g-pooled global grid, plus "return and land"."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrgl_bench.maps.gridmap import GridMap


@dataclass(frozen=True)
class SubgoalSpace:
    """``cells[i]`` is the flat cell subgoal ``i`` aims at; action ``land_action`` is return-and-land."""

    cells: np.ndarray
    global_shape: tuple[int, int]
    pool: int
    nearest_landing: np.ndarray
    """Per flat cell, the landing cell nearest by path (itself for unreachable cells' fallback)."""

    @property
    def num_subgoals(self) -> int:
        return len(self.cells)

    @property
    def land_action(self) -> int:
        return len(self.cells)

    @property
    def num_actions(self) -> int:
        return len(self.cells) + 1


def build_subgoal_space(gmap: GridMap, pool: int) -> SubgoalSpace:
    """Aim each g-by-g block at its centre cell, or at the nearest reachable free cell when the centre
    is blocked or unreachable (Euclidean nearest, ties broken by cell index)."""
    h, w = gmap.shape
    gh, gw = -(-h // pool), -(-w // pool)
    usable = np.flatnonzero(gmap.reachable().reshape(-1))
    ur, uc = np.divmod(usable, w)
    cells = np.empty(gh * gw, dtype=np.int64)
    for block in range(gh * gw):
        br, bc = divmod(block, gw)
        cr = min(br * pool + pool // 2, h - 1)
        cc = min(bc * pool + pool // 2, w - 1)
        d2 = (ur - cr) ** 2 + (uc - cc) ** 2
        cells[block] = usable[int(np.argmin(d2))]
    return SubgoalSpace(cells, (gh, gw), pool, _nearest_landing(gmap))


def _nearest_landing(gmap: GridMap) -> np.ndarray:
    """Per flat cell, the landing cell reached first by a multi-source BFS from all landing cells."""
    h, w = gmap.shape
    landing = np.flatnonzero(gmap.landing.reshape(-1))
    owner = np.full(h * w, landing[0], dtype=np.int64)
    free = ~gmap.blocked.reshape(-1)
    seen = np.zeros(h * w, dtype=bool)
    frontier = landing.copy()
    seen[frontier] = True
    owner[frontier] = frontier
    rows_cols = ((-1, 0), (1, 0), (0, -1), (0, 1))
    while len(frontier):
        fr, fc = np.divmod(frontier, w)
        nxt_cells = []
        for dr, dc in rows_cols:
            nr, nc = fr + dr, fc + dc
            ok = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
            cand = nr[ok] * w + nc[ok]
            src = owner[frontier[ok]]
            keep = free[cand] & ~seen[cand]
            cand, src = cand[keep], src[keep]
            cand, first = np.unique(cand, return_index=True)
            seen[cand] = True
            owner[cand] = src[first]
            nxt_cells.append(cand)
        frontier = np.unique(np.concatenate(nxt_cells)) if nxt_cells else np.empty(0, dtype=np.int64)
    return owner
