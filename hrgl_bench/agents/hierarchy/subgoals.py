"""The high level's action space: one subgoal per cell of the g-pooled global grid, plus "return and land"."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrgl_bench.maps.graph import UNREACHABLE, bfs_distances, map_graph, reachable_cells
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
    usable = np.flatnonzero(reachable_cells(gmap).reshape(-1))
    ur, uc = gmap.cell_of(usable)
    cells = np.empty(gh * gw, dtype=np.int64)
    for block in range(gh * gw):
        br, bc = divmod(block, gw)
        cr = min(br * pool + pool // 2, h - 1)
        cc = min(bc * pool + pool // 2, w - 1)
        d2 = (ur - cr) ** 2 + (uc - cc) ** 2
        cells[block] = usable[int(np.argmin(d2))]
    return SubgoalSpace(cells, (gh, gw), pool, _nearest_landing(gmap))


# Whose owner a cell reached at BFS level d + 1 takes, among its neighbours at level d: (drow, dcol) of that
# neighbour, first match wins. It is the order in which the original frontier search claimed cells (its moves
# N, S, W, E from the frontier reach a cell from its S, N, E, W neighbour), kept so subgoal plans do not change.
_OWNER_ORDER = ((1, 0), (-1, 0), (0, 1), (0, -1))


def _nearest_landing(gmap: GridMap) -> np.ndarray:
    """Per flat cell, the landing cell nearest by path: each cell takes the landing cell of a neighbour one
    BFS level closer (:data:`_OWNER_ORDER` breaks ties); cells no landing cell reaches get the first one."""
    h, w = gmap.shape
    landing = np.flatnonzero(gmap.landing.reshape(-1))
    dist = bfs_distances(map_graph(gmap), landing).reshape(h, w)
    owner = np.full((h, w), landing[0], dtype=np.int64)
    owner.reshape(-1)[landing] = landing
    padded = np.pad(dist, 1, constant_values=UNREACHABLE)
    for level in range(1, int(dist[dist != UNREACHABLE].max(initial=0)) + 1):
        todo = dist == level
        for dr, dc in _OWNER_ORDER:
            neighbour_closer = padded[1 + dr:1 + dr + h, 1 + dc:1 + dc + w] == level - 1
            take = todo & neighbour_closer
            owner[take] = np.roll(owner, (-dr, -dc), axis=(0, 1))[take]
            todo &= ~take
    return owner.reshape(-1)
