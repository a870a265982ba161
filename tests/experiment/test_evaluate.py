"""The evaluation's rules, each spelled once: how long an episode may last, what a missed milestone counts as,
and the names of the milestone metrics."""

import numpy as np

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.task import milestone_key
from hrgl_bench.experiment.evaluate import EpisodeLog, arrival_key, steps_to_milestone, summarise


def test_an_episode_lasts_at_most_max_steps_else_the_largest_battery():
    assert TaskConfig(battery_range=(30, 40)).max_episode_steps == 40
    assert TaskConfig(battery_range=(30, 40), max_steps=25).max_episode_steps == 25


def test_a_missed_milestone_counts_as_the_longest_episode():
    np.testing.assert_array_equal(steps_to_milestone(np.array([3, -1, 7, -1]), 40), [3, 40, 7, 40])


def test_the_milestone_metrics_are_named_by_the_rate_to_two_places():
    assert milestone_key(0.55) == "steps_to_0.55" and arrival_key(0.55) == "arrival_0.55"
    log = EpisodeLog([{"coverage": 0.6, "landed": 1.0, "crashed": 0.0, "cral": 0.6, "steps": 9.0, "return": 1.0,
                       "steps_to_0.55": 4.0},
                      {"coverage": 0.2, "landed": 0.0, "crashed": 1.0, "cral": 0.0, "steps": 12.0, "return": -9.0,
                       "steps_to_0.55": -1.0}])
    out = summarise(log, (0.55,), 12)
    assert out["arrival_0.55"] == 0.5 and out["steps_to_0.55"] == (4 + 12) / 2
