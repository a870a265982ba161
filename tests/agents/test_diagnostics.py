"""The mechanism diagnostics of the hierarchical agents, against values counted by hand on the tiny map."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hrgl_bench.agents.dqn.networks import flatten_obs
from hrgl_bench.agents.hierarchy import adjacency as adj
from hrgl_bench.agents.hierarchy.diagnostics import DecisionTally, LossWindow
from hrgl_bench.agents.hierarchy.landmarks import plan_first_landmark
from hrgl_bench.envs.config import Action
from hrgl_bench.experiment.budget import TrainConfig
from hrgl_bench.experiment.train import train
from hrgl_bench.maps.graph import bfs_distances, map_graph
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
    expected = int(bfs_distances(map_graph(core.map), int(agent.subgoals.cells[chosen]))[start])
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
    assert ctx.tally.goal_distance == bfs_distances(map_graph(core.map), goal_cell)[cell]
    assert ctx.tally.plans == 1 and ctx.tally.landmark_hops >= 1


# --- the mechanisms themselves, against hand computations ---------------------------------------------------

def test_the_pseudo_landmark_steps_delta_blocks_from_the_uav_toward_the_plans_first_landmark():
    agent = make_agent("hrgl", adjacency=dict(FAST_PSI))
    train(agent, TINY_TASK, TrainConfig(total_env_steps=1200, num_envs=4, eval_every=10_000, eval_episodes=1),
          gmap=parse_map_text(TINY))
    core = tiny_core(1, seed=3)
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    ctx = agent.option_state(core)
    high_obs = {k: obs[k][:1] for k in agent.high_spec.names}
    cell = int(core.pos[0])
    pseudo = agent._pseudo_landmarks(np.array([0]), core.pos[:1], high_obs, core, ctx)[0] * agent._norm
    here = np.array(divmod(cell, core.map.shape[1]), dtype=np.float64)
    # The plan, rebuilt here from its parts: the UAV, the coverage and target landmarks, the dynamic goal.
    block = agent.dynamic_goal_block(high_obs["global"][0, 3], cell)
    nodes = [cell, *agent._coverage_landmarks.tolist(),
             *agent._target_queue.top_where(core.coverage.uncovered_blocks(0), 10).tolist(),
             int(agent.subgoals.cells[block])]
    rc = np.array([divmod(n, core.map.shape[1]) for n in nodes], dtype=np.float64)
    with torch.no_grad():
        embedded = agent.adjacency.network.embed_positions(rc.astype(np.float32), agent.shape).numpy()
    path = plan_first_landmark(embedded, 0, len(nodes) - 1, agent.config.landmarks.cut_threshold)
    first = rc[path[1]]
    delta = agent.config.landmarks.pseudo_step * agent.subgoals.pool
    gap = np.linalg.norm(first - here)
    assert gap > 0
    np.testing.assert_allclose(np.linalg.norm(pseudo - here), min(delta, gap), rtol=1e-5)
    # On the segment from the UAV to the first landmark: the same direction.
    np.testing.assert_allclose((pseudo - here) / np.linalg.norm(pseudo - here), (first - here) / gap, atol=1e-5)


def test_the_adjacency_loss_equals_the_policy_weighted_hinge_by_hand():
    agent = make_agent("achmp", lambda_adj=1.0)
    train(agent, TINY_TASK, TrainConfig(total_env_steps=800, num_envs=4, eval_every=10_000, eval_episodes=1),
          gmap=parse_map_text(TINY))
    batch = agent.high.sample_batch(32)
    q_all = agent.high.online(flatten_obs(batch.obs, agent.high.spec, agent.high.device))
    total, metrics = agent._high_extra_loss(batch, q_all)
    with torch.no_grad():
        psi_s = agent.adjacency.network(batch.obs["position"].float()).numpy()
        psi_g = agent.adjacency.network(torch.from_numpy(agent._subgoal_rc / agent._norm)).numpy()
    valid = agent._loss_mask(batch.obs["position"], batch.obs["battery"]).numpy()
    logits = np.where(valid, q_all.detach().numpy() / agent.high.config.temperature, -np.inf)
    pi = np.exp(logits - logits.max(1, keepdims=True))
    pi /= pi.sum(1, keepdims=True)
    distance = np.sqrt(((psi_s[:, None, :] - psi_g[None, :, :]) ** 2).sum(-1))
    hinge = np.maximum(distance - agent.adjacency.epsilon, 0.0)
    expected = float((pi[:, :-1] * hinge).sum(1).mean())
    assert expected > 0.01  # psi spreads the tiny map: some chosen subgoals are penalised
    assert metrics["loss_adj"] == pytest.approx(expected, rel=1e-4)
    assert float(total.detach()) == pytest.approx(expected, rel=1e-4)  # lambda_adj = 1


def test_the_prefill_picks_uniformly_among_the_allowed_subgoals_then_stops():
    agent = make_agent("hrl", random_subgoal_steps=400)
    mask = np.zeros((20_000, agent.subgoals.num_actions), dtype=bool)
    allowed = np.array([0, 3, 4, 7])
    mask[:, allowed] = True
    picks = agent._random_choice(mask)
    assert set(np.unique(picks)) == set(allowed.tolist())
    counts = np.bincount(picks, minlength=agent.subgoals.num_actions)[allowed]
    assert np.abs(counts / len(picks) - 0.25).max() < 0.015  # 20k draws: sd of a share is 0.003
    calls = []
    original = agent.high.act
    agent.high.act = lambda *a, **k: calls.append(1) or original(*a, **k)
    train(agent, TINY_TASK, TrainConfig(total_env_steps=800, num_envs=4, eval_every=10_000, eval_episodes=1),
          gmap=parse_map_text(TINY))
    # The learned high level decides only once the prefill's 400 steps are spent (and in the evaluations).
    assert calls and agent.low.env_steps >= 400
