"""The core's same-step autoreset (:meth:`GridCore.step_autoreset`) against stepping, observing, resetting and
observing again by hand, on each way it writes the restarted envs' rows: the first-observation table of fixed
targets (:class:`StartViews`), and rebuilding the rows (random targets, or a table too big) from the static crop
table or from the strided windows of a map too big for that one."""

from __future__ import annotations

import numpy as np
import pytest

from hrgl_bench.envs import observation
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid import core as grid_core
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.observation import StartViews

SHORT = task_config_for_map("urban", battery_range=(4, 12), max_steps=10)


@pytest.mark.parametrize("start_table,crop_table,random_targets", [
    (True, True, False), (False, True, False), (False, False, False), (False, True, True)])
def test_step_autoreset_equals_step_then_reset_by_hand(start_table, crop_table, random_targets, monkeypatch):
    if not start_table:
        monkeypatch.setattr(grid_core, "START_TABLE_BYTES", 0)
    if not crop_table:  # the strided-window path of maps too big for the crop table
        monkeypatch.setattr(observation, "STATIC_TABLE_BYTES", 0)
    n = 5
    config = SHORT.with_overrides(random_targets=random_targets)
    fast, slow = GridCore(config, n, seed=4), GridCore(config, n, seed=4)
    assert (fast.observer._static_local is not None) == crop_table
    fast.reset()
    slow.reset()
    rng = np.random.default_rng(1)
    finished_total = 0
    for _ in range(60):
        actions = rng.integers(0, fast.num_actions, size=n)
        step = fast.step_autoreset(actions, final_info=True)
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
        assert np.array_equal(step.done, result.terminated | result.truncated)
        assert np.array_equal(step.final_return, metrics["return"]) and np.array_equal(step.final_steps,
                                                                                        metrics["steps"])
        assert not fast.done.any()
    assert finished_total > 10
    assert isinstance(fast._start_views, StartViews) == (start_table and not random_targets)


def test_step_autoreset_reports_nothing_when_no_episode_ends():
    core = GridCore(task_config_for_map("urban", battery_range=(50, 50)), 3, seed=0)
    core.reset()
    step = core.step_autoreset(np.full(3, 4))  # hover
    assert len(step.finished) == 0 and step.final_obs == {} and not step.done.any()
    assert step.final_metrics is None and step.final_masks is None
