"""The mechanism diagnostics of the hierarchical agents, against values counted by hand on the tiny map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrgl_bench.agents.hierarchy import adjacency as adj
from hrgl_bench.agents.hierarchy.diagnostics import DecisionTally, LossWindow
from hrgl_bench.envs.config import Action
from hrgl_bench.experiment.train import TrainConfig, train
from hrgl_bench.maps.graph import bfs_distances
from hrgl_bench.maps.loader import parse_map_text
from tests.agents.test_hierarchy import FAST_PSI, TINY, TINY_TASK, make_agent, tiny_core


def test_tally_bands_and_means_by_hand():
    tally = DecisionTally()
    tally.record_decisions(np.array([3, 7, 12]))
    # Lengths 2, 10, 10, 4; arrivals at distances 2 and 4 only; distances 2, 8, 25, 4.
    tally.record_options(np.array([2, 10, 10, 4]), np.array([True, False, False, True]), np.array([2, 8, 25, 4]))
    out = tally.summary()
    assert out["diag_subgoal_distance"] == pytest.approx(22 / 3)
    assert out["diag_option_length"] == pytest.approx(6.5)
    assert out["diag_arrival"] == pytest.approx(0.5)
    assert out["diag_arrival_d1_5"] == 1.0 and out["diag_share_d1_5"] == 0.5
    assert out["diag_arrival_d6_10"] == 0.0 and out["diag_share_d6_10"] == 0.25
    assert math.isnan(out["diag_arrival_d11_20"]) and out["diag_share_d11_20"] == 0.0
    assert out["diag_arrival_d21_plus"] == 0.0 and out["diag_share_d21_plus"] == 0.25
    tally.record_goal(0.5, 6)
    tally.record_goal(0.25, 10)
    tally.record_plan(1)
    tally.record_plan(3)
    assert tally.landmark_summary() == {"diag_goal_density": 0.375, "diag_goal_distance": 8.0,
                                        "diag_landmark_hops": 2.0}
    empty = DecisionTally().summary()
    assert all(math.isnan(v) or v == 0.0 for v in empty.values())


def test_loss_window_weights_by_updates_and_starts_anew():
    window = LossWindow(("loss_td", "loss_adj"))
    window.add({"loss_td": 1.0, "updates": 1.0})
    window.add({"loss_td": 4.0, "loss_adj": 2.0, "updates": 3.0})
    assert window.read() == {"diag_loss_td": pytest.approx(13 / 4), "diag_loss_adj": pytest.approx(2.0)}
    assert all(math.isnan(v) for v in window.read().values())


def test_decisions_and_options_are_tallied_with_their_bfs_distance():
    agent = make_agent("hrl", subgoal_horizon=3)
    core = tiny_core()
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    chosen = agent.subgoals.num_subgoals - 1  # the far corner's block
    agent.high.act = lambda *_a, **_k: np.array([chosen])
    start = int(core.pos[0])
    expected = int(bfs_distances(core.map.graph(), int(agent.subgoals.cells[chosen]))[start])
    assert expected > 3  # cannot be reached in k = 3 steps
    for _ in range(3):
        actions = agent.act(obs, core)
        core.step(np.array([int(Action.HOVER)]))  # hover: the option can only time out
        obs = core.observe()
    agent.act(obs, core)  # k = 3 actions taken: the option expires, a new decision is made
    tally = agent.option_state(core).tally
    assert tally.decisions == 2 and tally.subgoal_distance == pytest.approx(2 * expected)
    assert tally.options == 1 and tally.option_length == 3 and tally.arrivals == 0
    band = next(b for b, (lo, hi) in enumerate(((1, 5), (6, 10), (11, 20), (21, 10**9))) if lo <= expected <= hi)
    assert tally.band_options[band] == 1 and tally.band_options.sum() == 1
    assert actions.shape == (1,)


def test_read_diagnostics_keys_per_method_and_psi_accuracy_matches_the_reference():
    keys = {}
    for base in ("hrl", "achmp", "hrgl"):
        agent = make_agent(base)
        result = train(agent, TINY_TASK, TrainConfig(total_env_steps=1200, num_envs=4, eval_every=600,
                                                     eval_episodes=4), gmap=parse_map_text(TINY))
        # Every curve point has the same diagnostic columns.
        point_keys = [{k for k in p.metrics if k.startswith("diag_")} for p in result.curve]
        assert all(k == point_keys[0] for k in point_keys)
        keys[base] = point_keys[0]
        last = result.curve[-1].metrics
        assert 0 < last["diag_option_length"] <= 6 and np.isfinite(last["diag_loss_td"])
        if base != "hrl":
            reference = adj.adjacency_accuracy(agent.adjacency.network, agent.map, FAST_PSI.get("k_steps", 10),
                                               rng=0, epsilon=agent.adjacency.epsilon)
            assert agent.psi_accuracy() == pytest.approx(reference)
            assert 0.0 <= last["diag_psi_accuracy"] <= 1.0 and last["diag_loss_adj"] >= 0.0
    assert "diag_psi_accuracy" not in keys["hrl"] and "diag_loss_adj" not in keys["hrl"]
    assert keys["achmp"] - keys["hrl"] == {"diag_psi_accuracy", "diag_loss_adj"}
    assert keys["hrgl"] - keys["achmp"] == {"diag_loss_lm", "diag_goal_density", "diag_goal_distance",
                                            "diag_landmark_hops"}


def test_the_dynamic_goal_diagnostics_are_read_off_the_goal_block():
    agent = make_agent("hrgl")
    core = tiny_core()
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    agent.adjacency.epochs_trained = 1  # psi counts as trained: the landmark planning runs
    ctx = agent.option_state(core)
    high_obs = {k: obs[k][:1] for k in agent.high_spec.names}
    cell = int(core.pos[0])
    agent._pseudo_landmarks(np.array([0]), core.pos[:1], high_obs, core, ctx)
    block = agent.dynamic_goal_block(high_obs["global"][0, 3], cell)
    assert ctx.tally.goals == 1
    assert ctx.tally.goal_density == pytest.approx(float(high_obs["global"][0, 3].reshape(-1)[block]))
    goal_cell = int(agent.subgoals.cells[block])
    assert ctx.tally.goal_distance == bfs_distances(core.map.graph(), goal_cell)[cell]
    assert ctx.tally.plans == 1 and ctx.tally.landmark_hops >= 1
