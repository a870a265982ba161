"""The two line-of-sight rules: ``"uavsim"`` against a literal, slow statement of uavSim's shadowing rule, and
hand-worked cases of where the two rules differ (knight moves and corner touches)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.uavsim_png import MapImportWarning, load_png_map
from hrgl_bench.maps.visibility import visibility_table, visible_mask
from tests.maps.uavsim_fixtures import write_test_map


def uavsim_reference_view(obstacle: np.ndarray, row: int, col: int, half: int) -> np.ndarray:
    """What uavSim's camera sees from (row, col), computed the slow way its rule is stated: walk a ray to every
    border cell of the whole map, unshadowing cells until the first obstacle; then clip to the footprint and
    drop obstacle cells."""
    h, w = obstacle.shape
    lit = np.zeros((h, w), dtype=bool)

    def walk(x: int, y: int, x_end: int, y_end: int) -> None:
        dx, dy = abs(x_end - x), -abs(y_end - y)
        sx, sy = (1 if x_end > x else -1), (1 if y_end > y else -1)
        err = dx + dy
        lit[y, x] = True
        while (x, y) != (x_end, y_end):
            if 2 * err - dy > dx - 2 * err:
                err += dy
                x += sx
            else:
                err += dx
                y += sy
            if obstacle[y, x]:
                return
            lit[y, x] = True

    for c in range(w):
        walk(col, row, c, 0)
        walk(col, row, c, h - 1)
    for r in range(h):
        walk(col, row, 0, r)
        walk(col, row, w - 1, r)
    view = np.zeros((h, w), dtype=bool)
    view[max(0, row - half):row + half + 1, max(0, col - half):col + half + 1] = True
    return view & lit & ~obstacle


def as_map(obstacle: np.ndarray) -> GridMap:
    z = np.zeros_like(obstacle)
    return GridMap(name="los", obstacle=obstacle, nfz=z, landing=z, target=z, heights=z.astype(np.float32))


def assert_uavsim_rule_matches(obstacle: np.ndarray, half: int) -> int:
    gmap = as_map(obstacle)
    h, w = obstacle.shape
    for r in range(h):
        for c in range(w):
            expected = uavsim_reference_view(obstacle, r, c, half)
            assert np.array_equal(visible_mask(gmap, r, c, half, "uavsim"), expected), (r, c)
    return h * w


@pytest.mark.parametrize("shape,density,seed", [((9, 13), 0.25, 0), ((12, 12), 0.35, 1), ((14, 8), 0.15, 2),
                                                ((1, 7), 0.3, 3), ((6, 1), 0.3, 4)])
@pytest.mark.parametrize("half", [1, 2, 3])
def test_uavsim_rule_equals_uavsims_shadowing_on_random_maps(shape, density: float, seed: int, half: int) -> None:
    obstacle = np.random.default_rng(seed).random(shape) < density
    assert_uavsim_rule_matches(obstacle, half)


def test_uavsim_rule_equals_uavsims_shadowing_on_the_test_maps(tmp_path: Path) -> None:
    map_png, _, _ = write_test_map(tmp_path, "city32")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapImportWarning)
        gmap = load_png_map(map_png)
    table = visibility_table(gmap.obstacle, 2, "uavsim")
    for r, c in [(0, 0), (7, 7), (8, 8), (10, 3), (16, 21), (28, 30), (31, 31), (22, 30)]:
        got = visible_mask(as_map(gmap.obstacle), r, c, 2, "uavsim")
        assert np.array_equal(got, uavsim_reference_view(gmap.obstacle, r, c, 2)), (r, c)
    assert table.shape == (1024, 25)


def _both_views(size: int, obstacle: tuple[int, int], uav: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """uavSim's and the segment rule's visible cells (sensor half-size 2) on a size x size map with one
    obstacle cell."""
    blocked = np.zeros((size, size), dtype=bool)
    blocked[obstacle] = True
    gmap = as_map(blocked)
    return visible_mask(gmap, *uav, 2, "uavsim"), visible_mask(gmap, *uav, 2, "segment")


def test_knight_move_past_a_corner_obstacle() -> None:
    # From (7, 7) with an obstacle at (6, 8), the segment to (5, 8) crosses the obstacle's interior, so the
    # segment rule hides it; uavSim's walk toward the top-row cell (0, 9) steps up, up, then right:
    # (6, 7), (5, 7), (5, 8), never entering (6, 8), so uavSim sees it. The same holds mirrored for (6, 9).
    uav, seg = _both_views(15, obstacle=(6, 8), uav=(7, 7))
    assert uav[5, 8] and uav[6, 9] and not seg[5, 8] and not seg[6, 9]
    assert np.array_equal(uav & ~seg, np.isin(np.arange(225), [5 * 15 + 8, 6 * 15 + 9]).reshape(15, 15))


def test_corner_touch_blocks_uavsim_not_the_segment() -> None:
    # A 5x5 map, UAV at the centre, obstacle just north at (1, 2). The segment to the corner (0, 0) runs
    # through (1, 1) and only touches (1, 2)'s corner: seen. uavSim's only ray that ends at (0, 0) is the one
    # aimed at it, whose first step (|dx| = |dy|) is vertical, into (1, 2): stopped; no ray to another border
    # cell passes (0, 0). So uavSim does not see (0, 0), nor (0, 4) by symmetry.
    uav, seg = _both_views(5, obstacle=(1, 2), uav=(2, 2))
    assert seg[0, 0] and seg[0, 4] and not uav[0, 0] and not uav[0, 4]
    assert not (uav & ~seg).any() and (seg & ~uav).sum() == 2


def test_uav_on_an_obstacle_still_casts_rays() -> None:
    # uavSim's own rule marks the start and walks on from it; the obstacle cell itself is never seen.
    obstacle = np.zeros((5, 5), dtype=bool)
    obstacle[2, 2] = True
    view = visible_mask(as_map(obstacle), 2, 2, 1, "uavsim")
    assert not view[2, 2] and view.sum() == 8


def test_the_task_uses_the_chosen_rule() -> None:
    default = GridCore(TaskConfig(map="urban"), 1)
    uavsim = GridCore(TaskConfig(map="urban", line_of_sight="uavsim"), 1)
    assert np.array_equal(default.sensor, GridCore(TaskConfig(map="urban", line_of_sight="segment"), 1).sensor)
    assert not np.array_equal(default.sensor, uavsim.sensor)
    with pytest.raises(ValueError, match="line_of_sight must be one of segment, uavsim"):
        TaskConfig(line_of_sight="raycast")
