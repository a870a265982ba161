"""The grid graph: 4-neighbour moves between passable cells, its one BFS and its connected components.

Every shortest-path distance, shortest path and flood fill in the package goes through here: the action masks'
distances home, the planners' fields, the hierarchy's subgoal distances and nearest landing cells, HRAC's
adjacency test, the map's reachable area, the landmark goal's components and the MuJoCo waypoint low level's
routes (:func:`shortest_path`). Cells are flat indices
``row * width + col`` (:meth:`~hrgl_bench.maps.gridmap.GridMap.index_of`).

The BFS is scipy's ``breadth_first_order`` on the sparse graph, with the depths recovered from its tree by
pointer doubling. Several sources are searched at once from a virtual root joined to each of them. Measured
on metropolis (64x64), one field takes about 0.26 ms, against 3.9 ms for a numpy frontier expansion per
level and 0.37 ms for scipy's unweighted Dijkstra.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order

if TYPE_CHECKING:
    from hrgl_bench.maps.gridmap import GridMap

UNREACHABLE = np.iinfo(np.int32).max
"""Distance of a cell with no path to any source."""


def map_graph(gmap: GridMap) -> GridGraph:
    """The 4-neighbour moves between ``gmap``'s flyable (not blocked) cells, built once per map."""
    return gmap.memo("graph", lambda: GridGraph.over(~gmap.blocked))


def map_components(gmap: GridMap) -> tuple[np.ndarray, int]:
    """4-connected components of ``gmap``'s flyable cells: ``(labels, count)``, 0 = blocked (once per map)."""
    return gmap.memo("components", lambda: connected_components(~gmap.blocked))


def reachable_cells(gmap: GridMap) -> np.ndarray:
    """``(H, W)`` bool: the cells reachable by 4-connected moves from any landing zone, avoiding blocked cells."""

    def build() -> np.ndarray:
        labels, _ = map_components(gmap)
        parts = np.unique(labels[gmap.landing & (labels > 0)])
        return np.isin(labels, parts) & (labels > 0)

    return gmap.memo("reachable", build)


@dataclass(frozen=True, eq=False)
class GridGraph:
    """The 4-neighbour moves between the ``passable`` cells of an ``(H, W)`` grid."""

    passable: np.ndarray
    """(H, W) bool cells that can be entered."""
    edges: csr_matrix
    """(H*W, H*W) symmetric adjacency; cells that are not passable have no edges."""

    @classmethod
    def over(cls, passable: np.ndarray) -> GridGraph:
        passable = np.asarray(passable, dtype=bool)
        if passable.ndim != 2:
            raise ValueError(f"the passable mask must be 2-D, got shape {passable.shape}")
        h, w = passable.shape
        index = np.arange(h * w).reshape(h, w)
        across = passable[:, :-1] & passable[:, 1:]
        down = passable[:-1, :] & passable[1:, :]
        a = np.concatenate([index[:, :-1][across], index[:-1, :][down]])
        b = np.concatenate([index[:, 1:][across], index[1:, :][down]])
        rows, cols = np.concatenate([a, b]), np.concatenate([b, a])
        edges = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(h * w, h * w))
        return cls(passable, edges)

    @property
    def num_cells(self) -> int:
        return self.passable.size


def bfs_distances(graph: GridGraph, sources: np.ndarray | int | list[int]) -> np.ndarray:
    """``(H*W,)`` int32 moves from the nearest of ``sources`` (flat cells), :data:`UNREACHABLE` where there
    is no path. Sources must be passable: a blocked one is a caller's mistake, so it raises."""
    cells = np.unique(np.asarray(sources, dtype=np.int64).reshape(-1))
    if cells.size and not graph.passable.reshape(-1)[cells].all():
        raise ValueError("BFS sources must be unblocked (passable) cells")
    dist = np.full(graph.num_cells, UNREACHABLE, dtype=np.int32)
    if cells.size == 0:
        return dist
    if cells.size == 1:
        order, depth = _tree_depths(graph.edges, int(cells[0]))
    else:
        order, depth = _tree_depths(_with_root(graph.edges, cells), graph.num_cells)
        order, depth = order[1:], depth[1:] - 1  # drop the virtual root; its sources are one hop below it
    dist[order] = depth
    return dist


def shortest_path(graph: GridGraph, start: int, goal: int) -> np.ndarray:
    """``(n + 1,)`` int64 flat cells of a shortest 4-neighbour path from ``start`` to ``goal``, both included.

    It walks down ``goal``'s BFS distance field from ``start``; where several neighbours are one move closer it
    takes the lowest flat index, so the path is deterministic. ValueError if
    ``goal`` cannot be reached from ``start``.
    """
    start, goal = int(start), int(goal)
    if not graph.passable.reshape(-1)[start]:
        raise ValueError(f"shortest_path start cell {start} is not passable")
    dist = bfs_distances(graph, goal)
    if dist[start] == UNREACHABLE:
        raise ValueError(f"shortest_path: cell {goal} cannot be reached from cell {start}")
    path = np.empty(int(dist[start]) + 1, dtype=np.int64)
    path[0] = cell = start
    indptr, indices = graph.edges.indptr, graph.edges.indices
    for step in range(1, len(path)):
        nbrs = indices[indptr[cell]:indptr[cell + 1]]
        cell = int(nbrs[dist[nbrs] == dist[cell] - 1].min())
        path[step] = cell
    return path


def _with_root(edges: csr_matrix, cells: np.ndarray) -> csr_matrix:
    """``edges`` with one more node (index ``H*W``) pointing at each of ``cells``."""
    n = edges.shape[0]
    indptr = np.concatenate([edges.indptr, [edges.indptr[-1] + cells.size]])
    indices = np.concatenate([edges.indices, cells.astype(edges.indices.dtype)])
    data = np.ones(indices.size)
    return csr_matrix((data, indices, indptr), shape=(n + 1, n + 1))


def _tree_depths(edges: csr_matrix, root: int) -> tuple[np.ndarray, np.ndarray]:
    """The cells reached from ``root`` in BFS order and their int32 depths.

    scipy's BFS returns the tree but not the depths; pointer doubling over the tree recovers them in
    log2(depth) vectorised passes.
    """
    order, pred = breadth_first_order(edges, root, directed=True, return_predecessors=True)
    local = np.empty(edges.shape[0], dtype=np.int64)
    local[order] = np.arange(len(order))
    parents = pred[order]
    parents[0] = root
    jump = local[parents]  # index into `order` of each reached cell's parent; the root points at itself
    hops = np.ones(len(order), dtype=np.int32)
    hops[0] = 0
    # Invariant: hops[i] is the distance from cell order[i] up to its current ancestor order[jump[i]].
    while jump.any():
        hops = hops + hops[jump]
        jump = jump[jump]
    return order, hops


def connected_components(passable: np.ndarray) -> tuple[np.ndarray, int]:
    """4-connected components of a 2-D boolean grid: ``(labels, count)`` with int32 labels, 0 where not
    passable and 1..count numbered in raster order of each component's first cell."""
    mask = np.asarray(passable, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"binary map must be 2-D, got shape {mask.shape}")
    labels, count = ndimage.label(mask)  # the default structure is the 4-neighbour cross
    return labels.astype(np.int32, copy=False), int(count)
