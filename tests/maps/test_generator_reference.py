"""The generator's fast steps against the straightforward forms they replaced, kept here as references: the
generated maps must stay byte-identical for a given size, seed and config (suites train and evaluate on them)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrgl_bench.maps.generator import CELLS_PER_PAD, CityGeneratorConfig, _build_blocks, _pad_candidates, _place_landing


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
