"""Regression tests for the learning fixes of issue 10: each fails on the code before its fix."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.sparse.csgraph import dijkstra

from hrgl_bench.agents.dqn.learner import DoubleDQN, DQNConfig
from hrgl_bench.agents.dqn.networks import KeySpec, ObsSpec
from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.experiment.evaluate import run_episodes
from hrgl_bench.maps.graph import map_graph
from hrgl_bench.maps.loader import parse_map_text
from hrgl_bench.runner.suites import load_suites
from tests.agents.test_hierarchy import TINY, count_decisions, explore_steps, make_agent, tiny_core


def test_hindsight_relabels_do_not_count_as_env_steps():
    agent = make_agent("hrl", subgoal_horizon=4)
    core = tiny_core()
    explore_steps(agent, core, 12)
    stepped = int(core.steps[0])
    assert agent.low.replay.size > stepped  # relabelled copies were stored ...
    assert agent.low.env_steps == stepped  # ... but only real steps were counted


def test_the_suites_shared_learner_table_keeps_the_low_levels_own_learning_rate():
    suite = load_suites(["urban"])[0]
    params = suite.method_params("hrgl", "quick")
    assert params["low"]["lr"] == 3e-4  # the low level's own rate (HierarchyConfig's default)
    assert params["high"]["lr"] == 1e-4  # the suite's [learner] rate
    assert suite.method_params("flat", "quick")["lr"] == 1e-4


def test_double_dqn_target_maximises_over_the_allowed_next_actions_only():
    spec = ObsSpec((KeySpec("s", (2,), "float32"),))
    agent = DoubleDQN(spec, 2, DQNConfig(hidden_sizes=(), gamma=0.9, buffer_size=8, seed=0))
    with torch.no_grad():
        agent.online.head[0].weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 2.0]]))
        agent.online.head[0].bias.zero_()
        agent.target.head[0].weight.copy_(torch.tensor([[5.0, 0.0], [0.0, 1.0]]))
        agent.target.head[0].bias.copy_(torch.tensor([0.0, 0.5]))
    next_s = np.array([[1.0, 1.0], [1.0, 1.0]], np.float32)
    # online Q(s') = [1, 2]: unmasked the argmax is 1 (target 1.5); with action 1 forbidden it is 0 (target 5).
    agent.observe({"s": np.zeros_like(next_s)}, [0, 0], np.zeros(2, np.float32), {"s": next_s},
                  np.zeros(2, bool), next_mask=np.array([[True, True], [True, False]]))
    target = agent.td_target(agent.replay.get(np.arange(2)))
    assert torch.allclose(target, torch.tensor([0.9 * 1.5, 0.9 * 5.0]))


def test_evaluation_makes_no_high_level_decisions_for_envs_whose_episode_has_ended():
    agent = make_agent("hrl", subgoal_horizon=3)
    rows_per_call = count_decisions(agent)
    run_episodes(agent, tiny_core(3), 1)  # only env 0 has an episode to play
    assert rows_per_call and max(rows_per_call) == 1


RETURN_TASK = TaskConfig(map="tiny", battery_range=(25, 35), local_size=9, global_pool=2, action_mask="return")


def test_under_the_return_rule_every_hierarchical_episode_lands_even_untrained():
    gmap = parse_map_text(TINY)
    core = GridCore(RETURN_TASK, 4, seed=1, gmap=gmap)
    for base in ("hrl", "hrgl"):
        config = method_config(base, {"subgoal_horizon": 4, "voluntary_return": False}, 0)
        agent = build_agent(base, config, RETURN_TASK, 0, core=core)
        log = run_episodes(agent, core, 12)
        assert log.column("landed").all() and not log.column("crashed").any()
        flat = build_agent("flat", method_config("flat", {}, 0), RETURN_TASK, 0, core=core)
        assert run_episodes(flat, core, 8).column("landed").all()


def test_subgoals_whose_round_trip_does_not_fit_the_battery_are_masked():
    agent = make_agent("hrl", voluntary_return=False)
    home = agent.masker.home_dist
    pos = np.array([0, 0])
    budget = np.array([10, 1000])
    mask = agent.decision_mask(pos, budget, returns=True)
    cells = agent.subgoals.cells
    trip = np.array([abs(c // 10) + abs(c % 10) for c in cells])  # from (0, 0); TINY's blocks are off-path
    dist = agent._subgoal_dist[:, 0]
    assert (dist >= trip).all()
    fits = 10 - dist >= home[cells] + 1 + 2
    np.testing.assert_array_equal(mask[0, :-1], fits & (cells != 0))
    assert mask[1, :-1].sum() == (cells != 0).sum()  # a full battery fits every subgoal
    assert not mask[1, -1] and mask[0, -1] == (not fits.any())  # no voluntary return-and-land


def test_a_pretrained_low_level_is_made_once_and_shared(tmp_path, monkeypatch):
    from hrgl_bench.experiment import job
    from hrgl_bench.experiment.budget import TrainConfig
    from hrgl_bench.experiment.job import JobSpec, run_job

    calls = []
    original = job.pretrain_low_level
    monkeypatch.setattr(job, "pretrain_low_level", lambda *a, **k: calls.append(1) or original(*a, **k))
    task = TaskConfig(map="urban", battery_range=(30, 40), global_pool=3, action_mask="return", max_steps=40)
    outcomes, heard = {}, {}
    for base in ("hrl", "hrgl"):
        params = {"subgoal_horizon": 4, "pretrain_low_steps": 240, "low": {"learning_starts": 64}}
        spec = JobSpec("s", base, base, 0, task, params=params,
                       train=TrainConfig(total_env_steps=80, num_envs=4, eval_every=80, eval_episodes=2, eval_envs=2),
                       final_episodes=2)
        heard[base] = []
        outcomes[base] = run_job(spec, tmp_path / "s" / base / "seed0" / "checkpoint.pt",
                                 on_pretrain=lambda done, steps, b=base: heard[b].append((done, steps)))
    assert len(calls) == 1  # the second method loaded the first one's file
    # The one that pretrained reported its progress (every 8 env steps here: 240 // 40 = 6, at least the 8 envs);
    # the one that loaded it heard only that it was starting.
    assert heard["hrl"][0] == (0, 240) and heard["hrl"][-1] == (240, 240) and len(heard["hrl"]) > 10
    assert [d for d, _ in heard["hrl"]] == sorted(d for d, _ in heard["hrl"])
    assert heard["hrgl"] == [(0, 240)]
    files = sorted(p.name for p in (tmp_path / "s" / "pretrained").glob("*.pt"))
    assert len(files) == 1 and files[0] == f"low-{outcomes['hrl'].pretrained['key']}.pt"
    assert outcomes["hrl"].pretrained == outcomes["hrgl"].pretrained
    assert outcomes["hrl"].pretrained["env_steps"] == 240 and outcomes["hrl"].pretrained["updates"] > 0


# --- the losses' policy mask and the target-landmark ablation (issue 12's blind spots) -------------------------


def test_the_losses_weigh_only_the_subgoals_the_high_level_may_pick():
    agent = make_agent("achmp")
    core = tiny_core()
    h, w = core.map.shape
    cells = agent.subgoals.cells
    on_subgoal = int(cells[3])
    position = torch.tensor([[on_subgoal // w / (h - 1), on_subgoal % w / (w - 1)]], dtype=torch.float32)
    mask = agent._loss_mask(position).numpy()[0]
    expected = np.ones(agent.subgoals.num_actions, dtype=bool)
    expected[3] = False  # the subgoal under the UAV
    expected[agent.subgoals.land_action] = False  # return-and-land is never weighed
    np.testing.assert_array_equal(mask, expected)
    # Under the return rule the battery counts too (battery observation x the largest budget): a huge budget
    # fits every subgoal, a budget of 1 none (the position-only rule is then the fallback), and a budget of 20
    # fits g exactly when 20 - dist(pos, g) >= home_dist(g) + 3, with distances from scipy's shortest paths.
    agent._loss_battery_scale = 1000.0
    np.testing.assert_array_equal(agent._loss_mask(position, torch.tensor([[1.0]])).numpy()[0], expected)
    np.testing.assert_array_equal(agent._loss_mask(position, torch.tensor([[0.001]])).numpy()[0], expected)
    graph = map_graph(core.map).edges
    dist = dijkstra(graph, indices=on_subgoal, unweighted=True)[cells]
    landing = np.flatnonzero(core.map.landing.reshape(-1))
    home = dijkstra(graph, indices=landing, unweighted=True, min_only=True)[cells]
    mid = expected.copy()
    mid[:-1] &= 20 - dist >= home + 3
    assert 0 < mid.sum() < expected.sum()  # the budget of 20 really cuts some subgoals
    np.testing.assert_array_equal(agent._loss_mask(position, torch.tensor([[0.02]])).numpy()[0], mid)


@pytest.mark.parametrize("use_target", [True, False])
def test_the_target_landmark_switch_adds_or_removes_the_queue_from_planning(use_target, monkeypatch):
    from hrgl_bench.agents.hierarchy import landmarks as lm

    agent = make_agent("hrgl", landmarks={"use_coverage": False, "use_target": use_target})
    core = tiny_core()
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    ctx = agent.option_state(core)
    target_cells = np.flatnonzero(core.map.target.reshape(-1))[:3]
    agent._target_queue.offer(target_cells, np.array([3.0, 2.0, 1.0]))
    shown = agent.current_landmarks(core)
    assert sorted(shown.tolist()) == (sorted(target_cells.tolist()) if use_target else [])
    planned = []
    monkeypatch.setattr(lm, "plan_first_landmark", lambda points, *a: planned.append(len(points)) or [0])
    agent.adjacency.epochs_trained = 1  # psi counts as trained: landmark guidance is on
    high_obs = {k: obs[k][:1] for k in agent.high_spec.names}
    agent._pseudo_landmarks(np.array([0]), core.pos[:1], high_obs, core, ctx)
    # Nodes: the UAV, the queued target landmarks when switched on, the dynamic goal.
    assert planned == [2 + (3 if use_target else 0)]
