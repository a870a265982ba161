"""The grid graph: BFS distances and components on hand-made maps, against hand-derived values and scipy."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components as csgraph_components
from scipy.sparse.csgraph import shortest_path

from hrgl_bench.maps.graph import UNREACHABLE, GridGraph, bfs_distances, connected_components, map_graph
from hrgl_bench.maps.graph import shortest_path as grid_shortest_path
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.loader import parse_map_text

# 4 x 5: a wall down column 2 with its only gap in the bottom row, and a pocket (0, 4) walled in by '#'s.
#   col 0 1 2 3 4
#   0   L . # # .
#   1   . . # . #
#   2   . . # . .
#   3   . . . . .
POCKET = "L.##.\n..#.#\n..#..\n.....\n"
# Moves from (0, 0), worked by hand: down column 0 or 1, along the bottom row, then up column 3 or on to
# column 4; (0, 4) is cut off; walls are unreachable.
POCKET_FROM_ORIGIN = [
    [0, 1, None, None, None],
    [1, 2, None, 8, None],
    [2, 3, None, 7, 8],
    [3, 4, 5, 6, 7],
]


def pocket() -> GridMap:
    return parse_map_text(POCKET, validate=False)


def hand_field(rows: list[list[int | None]]) -> np.ndarray:
    return np.array([UNREACHABLE if d is None else d for row in rows for d in row], dtype=np.int32)


def scipy_distances(passable: np.ndarray, sources: list[int]) -> np.ndarray:
    """Shortest paths on the 4-neighbour graph by scipy, built here from the mask (not from GridGraph)."""
    h, w = passable.shape
    n = h * w
    adjacency = np.zeros((n, n))
    for r in range(h):
        for c in range(w):
            for nr, nc in ((r + 1, c), (r, c + 1)):
                if nr < h and nc < w and passable[r, c] and passable[nr, nc]:
                    adjacency[r * w + c, nr * w + nc] = adjacency[nr * w + nc, r * w + c] = 1
    dist = shortest_path(adjacency, unweighted=True, indices=sources).min(axis=0)
    out = np.full(n, UNREACHABLE, dtype=np.int32)
    out[np.isfinite(dist)] = dist[np.isfinite(dist)]
    return out


def test_distances_on_a_hand_made_map() -> None:
    gmap = pocket()
    dist = bfs_distances(map_graph(gmap), gmap.index_of(0, 0))
    assert dist.dtype == np.int32 and dist.shape == (20,)
    np.testing.assert_array_equal(dist, hand_field(POCKET_FROM_ORIGIN))
    np.testing.assert_array_equal(dist, scipy_distances(~gmap.blocked, [0]))


def test_several_sources_give_the_distance_to_the_nearest() -> None:
    gmap = pocket()
    sources = [gmap.index_of(0, 0), gmap.index_of(1, 3)]
    dist = bfs_distances(map_graph(gmap), sources).reshape(gmap.shape)
    assert dist[1, 3] == 0 and dist[3, 3] == 2 and dist[3, 2] == 3  # (3, 2): 3 from (1, 3), 5 from (0, 0)
    assert dist[3, 1] == 4 and dist[0, 4] == UNREACHABLE
    np.testing.assert_array_equal(dist.reshape(-1), scipy_distances(~gmap.blocked, sources))
    # The order and repetition of the sources do not matter.
    np.testing.assert_array_equal(bfs_distances(map_graph(gmap), sources[::-1] + sources).reshape(gmap.shape), dist)


def test_blocked_sources_are_refused_and_no_source_reaches_nothing() -> None:
    gmap = pocket()
    with pytest.raises(ValueError, match="unblocked"):
        bfs_distances(map_graph(gmap), [gmap.index_of(0, 2)])
    assert (bfs_distances(map_graph(gmap), []) == UNREACHABLE).all()
    # An isolated passable cell is its own field.
    alone = bfs_distances(map_graph(gmap), gmap.index_of(0, 4))
    assert alone[gmap.index_of(0, 4)] == 0 and (np.delete(alone, gmap.index_of(0, 4)) == UNREACHABLE).all()


def test_a_wall_with_one_door_is_walked_round() -> None:
    # 9 x 9: a wall down column 4 whose only gap is in the bottom row.
    gmap = parse_map_text("\n".join(["L...#...T"] + ["....#...."] * 7 + ["........."]) + "\n", validate=False)
    dist = bfs_distances(map_graph(gmap), gmap.index_of(0, 0)).reshape(gmap.shape)
    assert dist[0, 5] == 8 + 5 + 8  # down to the door row, across, and back up
    assert dist[8, 4] == 8 + 4 and dist[0, 4] == UNREACHABLE


@pytest.mark.parametrize("seed", range(4))
def test_distances_match_scipy_on_random_grids(seed: int) -> None:
    rng = np.random.default_rng(seed)
    passable = rng.random((9, 13)) > 0.3
    graph = GridGraph.over(passable)
    free = np.flatnonzero(passable)
    for sources in ([int(free[0])], rng.choice(free, size=4, replace=False).tolist()):
        np.testing.assert_array_equal(bfs_distances(graph, sources), scipy_distances(passable, sources))


def test_components_on_a_hand_made_map() -> None:
    labels, count = connected_components(~pocket().blocked)
    # Raster order of each component's first cell: the big part from (0, 0), then the pocket (0, 4).
    expected = np.array([[1, 1, 0, 0, 2],
                         [1, 1, 0, 1, 0],
                         [1, 1, 0, 1, 1],
                         [1, 1, 1, 1, 1]])
    assert count == 2 and labels.dtype == np.int32
    np.testing.assert_array_equal(labels, expected)


def reference_labels(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """4-connected components by a plain queue, numbered in raster order of their first cell."""
    h, w = mask.shape
    labels = np.zeros((h, w), dtype=np.int32)
    count = 0
    for r, c in zip(*np.nonzero(mask), strict=True):
        if labels[r, c]:
            continue
        count += 1
        labels[r, c] = count
        queue = deque([(r, c)])
        while queue:
            y, x = queue.popleft()
            for ny, nx in ((y - 1, x), (y + 1, x), (y, x - 1), (y, x + 1)):
                if 0 <= ny < h and 0 <= nx < w and mask[ny, nx] and not labels[ny, nx]:
                    labels[ny, nx] = count
                    queue.append((ny, nx))
    return labels, count


@pytest.mark.parametrize("seed", range(4))
def test_components_match_scipy_graph_components_and_a_plain_flood_fill(seed: int) -> None:
    mask = np.random.default_rng(seed).random((15, 12)) < 0.45
    labels, count = connected_components(mask)
    expected, expected_count = reference_labels(mask)
    assert count == expected_count
    np.testing.assert_array_equal(labels, expected)
    # The same partition as scipy's components of the 4-neighbour graph (labelled in their own order).
    graph_count, graph_labels = csgraph_components(GridGraph.over(mask).edges, directed=False)
    cells = np.flatnonzero(mask)
    assert graph_count - (mask.size - cells.size) == count  # blocked cells are singletons there
    pairs = set(zip(labels.reshape(-1)[cells].tolist(), graph_labels[cells].tolist(), strict=True))
    assert len(pairs) == count


def test_components_refuse_a_grid_that_is_not_2d() -> None:
    with pytest.raises(ValueError, match="2-D"):
        connected_components(np.ones(4, dtype=bool))


def test_cell_index_helpers_invert_each_other() -> None:
    gmap = pocket()
    assert gmap.index_of(2, 3) == 13 and gmap.cell_of(13) == (2, 3)
    rows, cols = gmap.cell_of(np.arange(20))
    np.testing.assert_array_equal(gmap.index_of(rows, cols), np.arange(20))
    assert rows.tolist() == [r for r in range(4) for _ in range(5)]


def test_shortest_path_walks_round_the_wall_by_hand() -> None:
    gmap = pocket()
    path = grid_shortest_path(map_graph(gmap), gmap.index_of(0, 0), gmap.index_of(1, 3))
    # 8 moves (POCKET_FROM_ORIGIN); of the equally short next cells, the lowest flat index: east to (0, 1) = 1
    # before south to (1, 0) = 5, then down column 1.
    assert [gmap.cell_of(int(c)) for c in path] == [(0, 0), (0, 1), (1, 1), (2, 1), (3, 1), (3, 2), (3, 3),
                                                     (2, 3), (1, 3)]
    assert grid_shortest_path(map_graph(gmap), 6, 6).tolist() == [6]


def test_shortest_path_refuses_an_unreachable_goal_or_a_blocked_start() -> None:
    gmap = pocket()
    with pytest.raises(ValueError, match="cell 4 cannot be reached from cell 0"):
        grid_shortest_path(map_graph(gmap), 0, gmap.index_of(0, 4))
    with pytest.raises(ValueError, match="start cell 2 is not passable"):
        grid_shortest_path(map_graph(gmap), 2, 0)
