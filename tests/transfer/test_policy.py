"""Subgoal mode: the high level's subgoals flown as waypoints, and what it refuses."""

import numpy as np
import pytest

from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.transfer.evaluate import make_task, play_episodes
from hrgl_bench.transfer.jobs import TransferError
from hrgl_bench.transfer.policy import SubgoalWaypointPolicy


def test_subgoal_mode_flies_to_a_subgoal_and_lands():
    config = task_config_for_map("urban", battery_range=(40, 40))
    agent = build_agent("hrl", method_config("hrl", {}, 0), config, 0)
    policy = SubgoalWaypointPolicy(agent, horizon=40)  # no re-decision on the way: the subgoal is 16 cells off
    task = make_task("mujoco", config, "subgoal", "nominal", 7)
    start = task.reset()
    assert start is not None
    goal_index = 0
    choices = iter([goal_index])
    land = agent.subgoals.land_action

    # A high level that picks one subgoal and then returns to land (a trained one decides the same way, by Q).
    def scripted(obs, explore, mask=None, bias=None):
        return np.full(len(obs["battery"]), next(choices, land), dtype=np.int64)

    agent.high.act = scripted
    cells = []
    play_episodes(policy, task, 1, on_step=lambda t, a, s: cells.append(int(t.pos[0])))
    metrics = task.metrics_of(0)
    subgoal = int(agent.subgoals.cells[goal_index])
    assert subgoal in cells, "the vehicle flew to the subgoal"
    assert metrics["termination"] == "landed" and metrics["landed"]
    assert bool(task.map.landing.flat[cells[-1]])


def test_subgoal_mode_needs_a_waypoint_task_and_a_hierarchy():
    config = task_config_for_map("urban")
    agent = build_agent("hrl", method_config("hrl", {}, 0), config, 0)
    discrete = make_task("mujoco", config, "discrete", "nominal", 0)
    obs = discrete.reset()
    policy = SubgoalWaypointPolicy(agent)
    policy.begin_episodes(discrete, np.array([0]))
    with pytest.raises(TransferError, match="action_mode='waypoint'"):
        policy.act(obs, discrete)
    with pytest.raises(TransferError, match="needs a hierarchical agent"):
        SubgoalWaypointPolicy(build_agent("flat", method_config("flat", {}, 0), config, 0))
