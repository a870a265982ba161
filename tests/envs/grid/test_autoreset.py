"""The core's same-step autoreset (:meth:`GridCore.step_autoreset`) against stepping, observing, resetting and
observing again by hand, on both of the observation builder's paths (the static crop table and the strided
windows of a map too big for the table)."""

from __future__ import annotations

import numpy as np
import pytest

from hrgl_bench.envs import observation
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore

SHORT = task_config_for_map("urban", battery_range=(4, 12), max_steps=10)


@pytest.mark.parametrize("table", [True, False])
def test_step_autoreset_equals_step_then_reset_by_hand(table, monkeypatch):
    if not table:  # the strided-window path of maps too big for the crop table
        monkeypatch.setattr(observation, "STATIC_TABLE_BYTES", 0)
    n = 5
    fast, slow = GridCore(SHORT, n, seed=4), GridCore(SHORT, n, seed=4)
    assert (fast.observer._static_local is not None) == table
    fast.reset()
    slow.reset()
    rng = np.random.default_rng(1)
    finished_total = 0
    for _ in range(60):
        actions = rng.integers(0, fast.num_actions, size=n)
        step = fast.step_autoreset(actions, final_masks=True)
        result = slow.step(actions)
        last = {k: v.copy() for k, v in slow.observe().items()}
        ended = np.flatnonzero(result.terminated | result.truncated)
        masks = slow.action_masks()[ended]
        metrics = slow.read_metrics(lambda column, ended=ended: column[ended])
        slow.reset(ended, observe=False)
        expected = slow.observe()
        assert np.array_equal(step.finished, ended)
        finished_total += len(ended)
        for key in expected:
            assert np.array_equal(step.obs[key], expected[key]), key
            if len(ended):
                assert np.array_equal(step.final_obs[key], last[key][ended]), key
        if len(ended):
            assert np.array_equal(step.final_masks, masks)
            for key, value in metrics.items():
                assert np.array_equal(step.final_metrics[key], value), key
        assert np.array_equal(step.result.reward, result.reward)
        assert not fast.done.any()
    assert finished_total > 10


def test_step_autoreset_reports_nothing_when_no_episode_ends():
    core = GridCore(task_config_for_map("urban", battery_range=(50, 50)), 3, seed=0)
    core.reset()
    step = core.step_autoreset(np.full(3, 4))  # hover
    assert len(step.finished) == 0 and step.final_obs == {} and step.final_masks is None
