"""The generator's fast steps against the straightforward forms they replaced, kept here as references: the
generated maps must stay byte-identical for a given size, seed and config (suites train and evaluate on them)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrgl_bench.maps.generator import (
    CELLS_PER_PAD,
    CityGeneratorConfig,
    _build_blocks,
    _pad_candidates,
    _place_landing,
    generate_map_from_spec,
)
from hrgl_bench.maps.graph import reachable_cells
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.visibility import blocker_offsets, footprint_offsets, seeable_cells, visibility_table


def reference_place_landing(free: np.ndarray, street: np.ndarray, rng: np.random.Generator,
                            cfg: CityGeneratorConfig) -> np.ndarray:
    """The original placement: each pad's gap recomputed against every pad placed before it."""
    h, w = free.shape
    landing = np.zeros((h, w), dtype=bool)
    count = cfg.landing_pad_count or max(1, math.ceil(h * w / CELLS_PER_PAD))
    corners, pad = _pad_candidates(free, street, cfg.landing_pad_size)
    if pad == 0:
        return landing
    placed: list[np.ndarray] = []
    for _ in range(count):
        if placed:
            prev = np.array(placed)
            gap = np.abs(corners[:, None, :] - prev[None, :, :]).max(axis=2).min(axis=1)
            ok = gap >= pad + 1
            if not ok.any():
                break
            far = gap >= np.quantile(gap[ok], 0.8)
            choices = np.flatnonzero(ok & far)
        else:
            choices = np.arange(len(corners))
        r, c = corners[int(choices[rng.integers(len(choices))])]
        landing[r:r + pad, c:c + pad] = True
        placed.append(np.array([r, c]))
    return landing


CASES = [((32, 32), 0, CityGeneratorConfig()), ((96, 80), 1, CityGeneratorConfig()),
         ((128, 128), 2, CityGeneratorConfig()), ((64, 64), 3, CityGeneratorConfig(landing_pad_count=60)),
         ((40, 40), 4, CityGeneratorConfig(landing_pad_size=3, landing_pad_count=30)),
         # Dense blocks leave few corners: the placement runs out of room and stops early.
         ((24, 24), 5, CityGeneratorConfig(building_density=1.0, passage_probability=0.0, landing_pad_count=80))]


@pytest.mark.parametrize("shape,seed,cfg", CASES)
def test_landing_placement_equals_the_reference(shape: tuple[int, int], seed: int, cfg: CityGeneratorConfig) -> None:
    obstacle, _, in_block = _build_blocks(shape, np.random.default_rng(seed), cfg)
    fast_rng, ref_rng = np.random.default_rng(100 + seed), np.random.default_rng(100 + seed)
    fast = _place_landing(~obstacle, ~in_block, fast_rng, cfg)
    expected = reference_place_landing(~obstacle, ~in_block, ref_rng, cfg)
    assert fast.any()
    np.testing.assert_array_equal(fast, expected)
    # The same draws were made, so whatever the generator draws next is unchanged too.
    assert fast_rng.integers(1 << 62) == ref_rng.integers(1 << 62)


def reference_segment_table(obstacle: np.ndarray, half_size: int) -> np.ndarray:
    """The original segment-rule table: one gather over every cell per footprint offset and blocker."""
    h, w = obstacle.shape
    offsets = footprint_offsets(half_size)
    rows, cols = np.divmod(np.arange(h * w), w)
    padded = np.pad(obstacle, half_size, constant_values=True)
    visible = np.empty((h * w, len(offsets)), dtype=bool)
    for k, ((dr, dc), blockers) in enumerate(zip(offsets, blocker_offsets(half_size), strict=True)):
        tr, tc = rows + dr, cols + dc
        ok = (tr >= 0) & (tr < h) & (tc >= 0) & (tc < w)
        ok &= ~padded[rows + dr + half_size, cols + dc + half_size]
        for br, bc in blockers:
            ok &= ~padded[rows + br + half_size, cols + bc + half_size]
        visible[:, k] = ok
    return visible


def reference_seeable(gmap: GridMap, half_size: int, rule: str) -> np.ndarray:
    """The original scatter: every reachable cell marks what its row of the table sees."""
    table = visibility_table(gmap.obstacle, half_size, rule)
    reach = np.flatnonzero(reachable_cells(gmap))
    rows, cols = np.divmod(reach, gmap.shape[1])
    seen = np.zeros(gmap.shape, dtype=bool)
    for k, (dr, dc) in enumerate(footprint_offsets(half_size)):
        ok = table[reach, k]
        seen[rows[ok] + dr, cols[ok] + dc] = True
    return seen


def random_map(shape: tuple[int, int], density: float, seed: int) -> GridMap:
    """Random obstacles with a landing cell on a free one, so some part of the map is reachable."""
    rng = np.random.default_rng(seed)
    obstacle = rng.random(shape) < density
    landing = np.zeros(shape, dtype=bool)
    free = np.flatnonzero(~obstacle)
    landing.flat[free[rng.integers(free.size)] if free.size else 0] = True
    obstacle &= ~landing
    z = np.zeros(shape, dtype=bool)
    return GridMap(name="random", obstacle=obstacle, nfz=(rng.random(shape) < 0.05) & ~landing, landing=landing,
                   target=z, heights=z.astype(np.float32))


SHAPES = [((1, 1), 0.0, 0), ((1, 9), 0.2, 1), ((7, 1), 0.2, 2), ((13, 17), 0.3, 3), ((40, 25), 0.45, 4),
          ((64, 64), 0.1, 5)]


@pytest.mark.parametrize("half", [0, 1, 2, 3])
@pytest.mark.parametrize("shape,density,seed", SHAPES)
def test_segment_table_equals_the_reference(shape: tuple[int, int], density: float, seed: int, half: int) -> None:
    obstacle = random_map(shape, density, seed).obstacle
    table = visibility_table(obstacle, half)
    assert table.flags.c_contiguous and table.dtype == bool
    np.testing.assert_array_equal(table, reference_segment_table(obstacle, half))


@pytest.mark.parametrize("rule", ["segment", "uavsim"])
@pytest.mark.parametrize("half", [0, 2, 3])
@pytest.mark.parametrize("shape,density,seed", SHAPES)
def test_seeable_cells_equal_the_reference(shape: tuple[int, int], density: float, seed: int, half: int,
                                           rule: str) -> None:
    gmap = random_map(shape, density, seed)
    np.testing.assert_array_equal(seeable_cells(gmap, half, rule), reference_seeable(gmap, half, rule))


@pytest.mark.parametrize("spec", ["generated:24x24:seed=101", "generated:48x64:seed=7", "generated:96x96:seed=1"])
def test_seeable_cells_of_generated_maps_equal_the_reference(spec: str) -> None:
    gmap = generate_map_from_spec(spec)
    for half in (1, 2):
        np.testing.assert_array_equal(seeable_cells(gmap, half), reference_seeable(gmap, half, "segment"))
