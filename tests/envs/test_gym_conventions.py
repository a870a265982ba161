"""gymnasium 1.x's conventions on the grid envs: list seeds on vector reset."""

from __future__ import annotations

import numpy as np
import pytest

import hrgl_bench  # noqa: F401  (registers the environments)
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.env import GridCoverageEnv, GridCoverageVectorEnv

# Short batteries, so that a few hundred steps end many episodes (by landing, crash and truncation).
SHORT = task_config_for_map("urban", battery_range=(5, 12), max_steps=9)


def _same_obs(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


# --- seeds --------------------------------------------------------------------------------------------------

def test_vector_reset_takes_one_seed_per_env():
    vec = GridCoverageVectorEnv(4, SHORT)
    obs, _ = vec.reset(seed=[7, 3, 11, 0])
    for i, seed in enumerate((7, 3, 11, 0)):
        single, _ = GridCoverageEnv(SHORT).reset(seed=seed)
        assert _same_obs({k: v[i] for k, v in obs.items()}, single)
    # An int is the list [seed, seed + 1, ...], as in gymnasium's vector envs.
    listed, _ = vec.reset(seed=[5, 6, 7, 8])
    counted, _ = vec.reset(seed=5)
    assert _same_obs(listed, counted)


def test_a_none_seed_keeps_that_envs_generator():
    vec, reference = GridCoverageVectorEnv(3, SHORT), GridCoverageVectorEnv(3, SHORT)
    vec.reset(seed=0)
    reference.reset(seed=0)
    obs, _ = vec.reset(seed=[None, 40, None])
    expected, _ = reference.reset()  # no reseeding: each env's next episode from its own generator
    fresh, _ = GridCoverageEnv(SHORT).reset(seed=40)
    for i in (0, 2):
        assert _same_obs({k: v[i] for k, v in obs.items()}, {k: v[i] for k, v in expected.items()})
    assert _same_obs({k: v[1] for k, v in obs.items()}, fresh)


@pytest.mark.parametrize("seed,error,words", [
    ([0, 1, 2], ValueError, "expected 4, got 3"),
    ([0, 1, -2, 3], ValueError, "seed[2] must be an int >= 0 or None, got -2"),
    ([0, 1.5, 2, 3], ValueError, "seed[1] must be an int >= 0 or None, got 1.5"),
    ("0123", TypeError, "got '0123' (str)"),
    (1.5, TypeError, "got 1.5 (float)"),
])
def test_bad_seeds_are_refused_by_value(seed, error, words):
    with pytest.raises(error) as caught:
        GridCoverageVectorEnv(4, SHORT).reset(seed=seed)
    assert words in str(caught.value)
