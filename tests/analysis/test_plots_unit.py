"""Trajectory pictures recompute coverage from the path exactly as the environment counts it."""

from __future__ import annotations

import numpy as np

from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.analysis.plots import uncovered_after
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.experiment.evaluate import run_episodes


def test_replayed_coverage_matches_the_environment():
    for name, policy in (("urban", "greedy"), ("mahan", "boustrophedon")):
        config = task_config_for_map(name)
        core = GridCore(config, 1, seed=3)
        log = run_episodes(make_reference_policy(policy), core, 1, record_trajectories=True)
        uncovered = uncovered_after(core.map, [list(p) for p in log.trajectories[0]], config.sensor_half_size)
        coverage = 1.0 - uncovered.sum() / core.map.target.sum()
        assert np.isclose(coverage, log.records[0]["coverage"]), name
