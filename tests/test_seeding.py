"""Random streams of a job (hrgl_bench.seeding): independent across seeds and purposes, paired across methods."""

from __future__ import annotations

import numpy as np
import pytest

from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.seeding import PURPOSES, derived_seed, stream


def starts(seed, episodes: int = 6, n: int = 8) -> list[list[tuple[int, int]]]:
    """Per env, the (battery, start cell) of its first episodes."""
    core = GridCore(task_config_for_map("urban"), n, seed=seed)
    out = [[] for _ in range(n)]
    for _ in range(episodes):
        core.reset()
        for i in range(n):
            out[i].append((int(core.battery[i]), int(core.pos[i])))
    return out


def test_purposes_are_pinned():
    # Changing a purpose's number changes every stream, hence every published result.
    assert PURPOSES == {"train-envs": 1, "curve-eval": 2, "final-eval": 3, "high": 11, "low": 12, "rnd": 13,
                        "adjacency": 14, "prefill": 15, "flat": 16, "reference": 17,
                        "pretrain": 18}


def test_integer_seeds_keep_gymnasiums_seed_plus_i_convention():
    # Env 1 of a batch seeded 0 replays env 0 of a batch seeded 1: the overlap the streams below avoid.
    assert starts(0)[1] == starts(1)[0]


def test_streams_of_different_seeds_share_no_env():
    a, b = starts(stream(0, "train-envs")), starts(stream(1, "train-envs"))
    assert all(x != y for x in a for y in b)
    assert starts(stream(0, "train-envs")) == a  # and a stream replays exactly


def test_purposes_of_one_seed_are_distinct_streams():
    assert starts(stream(0, "final-eval")) != starts(stream(0, "train-envs"))
    assert derived_seed(0, "high") != derived_seed(0, "low") != derived_seed(1, "high")
    assert derived_seed(3, "low") == derived_seed(3, "low") < 2**63


def test_bad_streams_are_named():
    with pytest.raises(ValueError, match="unknown random stream 'tain'"):
        stream(0, "tain")
    with pytest.raises(ValueError, match="non-negative"):
        stream(-1, "train-envs")
    assert isinstance(stream(np.int64(2), "low"), np.random.SeedSequence)
