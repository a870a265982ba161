"""The hierarchical agents (HRL, ACHMP, HRGL), the flat reference, and agent checkpoints."""

from __future__ import annotations

import gc
import weakref

import numpy as np
import pytest
import torch

from hrgl_bench.agents.base import LearningAgent, RandomPolicy
from hrgl_bench.agents.dqn.networks import ObsSpec
from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.agents.hierarchy.agent import HierarchicalAgent
from hrgl_bench.agents.hierarchy.config import HierarchyConfig
from hrgl_bench.agents.hierarchy.subgoals import build_subgoal_space
from hrgl_bench.envs.config import Action, TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.experiment.budget import TrainConfig
from hrgl_bench.experiment.evaluate import run_episodes
from hrgl_bench.experiment.job import CheckpointLayoutError, JobSpec, load_agent, save_agent
from hrgl_bench.experiment.train import train
from hrgl_bench.maps.graph import bfs_distances, map_graph, reachable_cells
from hrgl_bench.maps.loader import parse_map_text
from hrgl_bench.typed import ConfigError

# Targets in four separate places around two buildings; a random walk from the pad sees few of them.
TINY = """\
LL....TTTT
LL....TTTT
...##.....
...##.....
TT......##
TT......##
..........
TTTT...TTT
"""
TINY_TASK = TaskConfig(map="tiny", battery_range=(25, 35), local_size=9, global_pool=2)
FAST_PSI = {"pretrain_after_steps": 500, "retrain_every_steps": 1000, "pretrain_epochs": 5,
            "retrain_epochs": 2, "pairs_per_epoch": 1024}


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/agents/conftest.py


def tiny_core(n: int = 1, seed: int = 0) -> GridCore:
    return GridCore(TINY_TASK, n, seed=seed, gmap=parse_map_text(TINY))


def params_for(base: str) -> dict:
    params: dict = {"subgoal_horizon": 6} if base in ("hrl", "achmp", "hrgl") else {}
    if base in ("achmp", "hrgl"):
        params["adjacency"] = dict(FAST_PSI)
    return params


def make_agent(base: str, seed: int = 0, **extra):
    core = tiny_core()
    config = method_config(base, {**params_for(base), **extra}, seed)
    return build_agent(base, config, TINY_TASK, seed, core=core)


# --- subgoal space ----------------------------------------------------------------------------------------

def test_subgoals_aim_at_block_centres_or_the_nearest_free_cell():
    gmap = parse_map_text(TINY)
    space = build_subgoal_space(gmap, 2)
    assert space.global_shape == (4, 5) and space.num_actions == 21 and space.land_action == 20
    w = gmap.shape[1]
    assert space.cells[0] == 1 * w + 1  # block (0, 0): its centre (1, 1) is free
    # Block (1, 1) covers rows 2-3, cols 2-3; its centre (3, 3) is a building: the nearest free cell is used.
    centre_blocked = space.cells[1 * 5 + 1]
    assert not gmap.blocked.reshape(-1)[centre_blocked]
    r, c = divmod(int(centre_blocked), w)
    assert (r - 3) ** 2 + (c - 3) ** 2 == 1
    assert all(reachable_cells(gmap).reshape(-1)[space.cells])


def test_nearest_landing_follows_paths_not_straight_lines():
    gmap = parse_map_text("L.#.L\n..#..\n..T..\n")
    space = build_subgoal_space(gmap, 1)
    dist_left = bfs_distances(map_graph(gmap), 0).reshape(gmap.shape)
    assert space.nearest_landing[1] == 0 and space.nearest_landing[3] == 4
    assert dist_left[0, 3] == 7  # around the wall


# --- the low level ---------------------------------------------------------------------------------------

def test_goal_features_and_intrinsic_reward():
    agent = make_agent("hrl")
    w = 10
    feat = agent.goal_features(np.array([0]), np.array([3 * w + 9]), np.array([True]))[0]
    assert feat[0] == pytest.approx(3 / 10) and feat[1] == pytest.approx(9 / 10)
    assert feat[2] == pytest.approx(3 / 4) and feat[3] == 1.0  # 9 cells clipped at the local half-size 4
    assert list(feat[4:]) == [1.0, 1.0, 1.0]
    reward = agent._intrinsic(np.array([0, 5]), np.array([3 * w + 4, 5]), np.array([False, True]))
    assert reward[0] == pytest.approx(-5 / 10) and reward[1] == pytest.approx(1.0)


def test_options_end_after_k_steps_or_on_arrival_with_smdp_discounting():
    agent = make_agent("hrl", subgoal_horizon=3)
    core = tiny_core()
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    ctx = agent.option_state(core)
    agent.act(obs, core, explore=True)
    ctx.subgoal[0] = core.map.shape[1] * 7 + 9  # far away: the option must time out at k = 3
    ctx.returning[0] = False
    gamma = agent.high.config.gamma
    rewards = []
    for step in range(3):
        actions = np.array([int(Action.HOVER)])
        ctx.scripted[0] = False
        before = {k: v.copy() for k, v in obs.items()}
        result = core.step(actions)
        rewards.append(result.reward[0])
        agent.observe(before, actions, result, core.observe(), core)
        assert ctx.needs_decision[0] == (step == 2)
        obs = core.observe()
        if step < 2:
            agent.act(obs, core, explore=True)
            ctx.subgoal[0] = core.map.shape[1] * 7 + 9
    replay = agent.high.replay
    assert replay.size == 1
    assert replay.reward[0] == pytest.approx(sum(r * gamma ** i for i, r in enumerate(rewards)))
    assert replay.discount[0] == pytest.approx(gamma ** 3)


def test_return_and_land_flies_home_and_lands():
    agent = make_agent("hrl")
    core = tiny_core()
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    ctx = agent.option_state(core)
    ctx.needs_decision[0] = False
    ctx.returning[0] = True
    ctx.subgoal[0] = core.pos[0]  # already on its landing subgoal
    actions = agent.act(obs, core, explore=False)
    assert actions[0] == core.actions.index(Action.LAND)
    result = core.step(actions)
    assert result.terminated[0] and core.landed[0]


def explore_steps(agent, core: GridCore, steps: int) -> None:
    """Act, step and observe for up to ``steps`` steps of env 0's first episode (no updates)."""
    obs = core.reset()
    agent.begin_episodes(core, np.arange(core.num_envs))
    for _ in range(steps):
        actions = agent.act(obs, core, explore=True)
        before = {k: v.copy() for k, v in obs.items()}
        result = core.step(actions)
        agent.observe(before, actions, result, core.observe(), core)
        obs = core.observe()
        if result.terminated[0]:
            break


def test_hindsight_relabels_each_option_with_the_cell_it_reached():
    agent = make_agent("hrl", subgoal_horizon=4)
    explore_steps(agent, tiny_core(), 4)
    replay = agent.low.replay
    relabelled = replay.size - 4
    assert relabelled >= 1
    # The last relabelled transition reaches its goal: done, with the arrival bonus, zero offset after it.
    last = replay.size - 1
    assert replay.done[last] and replay.reward[last] == pytest.approx(1.0)
    assert np.allclose(replay.next_obs["goal"][last, :6], 0.0)


# --- ACHMP and HRGL wiring ------------------------------------------------------------------------------

def test_unknown_method_and_bad_parameters_are_named():
    with pytest.raises(ConfigError, match="unknown method 'hrgll'"):
        method_config("hrgll", {}, 0)
    with pytest.raises(ConfigError, match=r"method\.landmarks\.use_coverge: unknown key"):
        method_config("hrgl", {"landmarks": {"use_coverge": False}}, 0)
    with pytest.raises(ConfigError, match=r"method\.lambda_adj: expected a number"):
        method_config("achmp", {"lambda_adj": "big"}, 0)


@pytest.mark.parametrize("mode", ["soft", "hard"])
def test_achmp_adds_the_adjacency_loss_once_psi_is_trained(mode):
    agent = make_agent("achmp", adjacency_mode=mode)
    core = tiny_core(4)
    train(agent, TINY_TASK, TrainConfig(total_env_steps=800, num_envs=4, eval_every=10_000, eval_episodes=1),
          gmap=core.map)
    assert agent.adjacency.epochs_trained > 0
    metrics = agent.high.update(agent.high.sample_batch(), agent._high_extra_loss)
    if mode == "soft":
        assert metrics["loss_adj"] >= 0.0 and "loss_adj" in metrics
    else:
        assert "loss_adj" not in metrics
        mask = agent._hard_mask({"position": np.array([[0.0, 0.0]], dtype=np.float32)})
        assert mask.any() and mask[0, -1]


def test_hrgl_stores_pseudo_landmarks_and_adds_the_landmark_loss():
    agent = make_agent("hrgl")
    train(agent, TINY_TASK, TrainConfig(total_env_steps=1200, num_envs=4, eval_every=10_000, eval_episodes=1),
          gmap=parse_map_text(TINY))
    stored = agent._pseudo_side[: agent.high.replay.size]
    assert (~np.isnan(stored[:, 0])).any()
    assert np.nanmax(stored) <= 1.0 + 1e-6 and np.nanmin(stored) >= -1e-6
    assert len(agent._coverage_landmarks) > 0
    batch = agent.high.sample_batch(512)
    metrics = agent.high.update(batch, agent._high_extra_loss)
    assert "loss_lm" in metrics and "loss_adj" in metrics


def test_landmark_ablations_switch_the_sources_off():
    agent = make_agent("hrgl", landmarks={"use_coverage": False, "use_target": False})
    train(agent, TINY_TASK, TrainConfig(total_env_steps=1200, num_envs=4, eval_every=10_000, eval_episodes=1),
          gmap=parse_map_text(TINY))
    assert len(agent._coverage_landmarks) == 0


# --- learning --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("base", ["hrl", "achmp", "hrgl", "flat"])
def test_short_training_beats_the_random_policy(base):
    random_cov = run_episodes(RandomPolicy(0), tiny_core(10, seed=1), 20).mean("coverage")
    agent = make_agent(base)
    result = train(agent, TINY_TASK, TrainConfig(total_env_steps=3000, num_envs=8, eval_every=10_000,
                                                 eval_episodes=20), gmap=parse_map_text(TINY))
    learned = result.curve[-1].metrics["coverage"]
    assert learned > random_cov + 0.1, (base, learned, random_cov)


def test_training_is_deterministic_under_a_seed():
    def weights():
        agent = make_agent("hrl")
        train(agent, TINY_TASK, TrainConfig(total_env_steps=600, num_envs=4, eval_every=10_000, eval_episodes=1),
              gmap=parse_map_text(TINY))
        return torch.cat([p.flatten() for p in agent.low.online.parameters()])

    assert torch.equal(weights(), weights())


# --- checkpoints ------------------------------------------------------------------------------------------

def _spec(task: TaskConfig, base: str) -> JobSpec:
    return JobSpec(suite="test", method=base, base=base, seed=0, task=task, params=params_for(base))


def test_checkpoint_round_trip_and_layout_mismatch(tmp_path):
    task = TaskConfig(map="urban", battery_range=(20, 30))
    for base in ("hrgl", "flat"):
        config = method_config(base, params_for(base), 0)
        agent = build_agent(base, config, task, 0)
        train(agent, task, TrainConfig(total_env_steps=400, num_envs=4, eval_every=10_000, eval_episodes=1))
        path = save_agent(tmp_path / f"{base}.pt", agent, _spec(task, base))
        loaded, payload = load_agent(path, task)
        assert payload["base"] == base
        assert all(p.suffix == ".pt" for p in tmp_path.iterdir())  # the atomic writer left no temp file behind
        for level, learner in agent.learners().items():  # every level's weights, bit for bit, and its counters
            twin = loaded.learners()[level]
            assert (twin.env_steps, twin.updates) == (learner.env_steps, learner.updates)
            for key, value in learner.online.state_dict().items():
                assert torch.equal(value, twin.online.state_dict()[key]), (base, level, key)
        core = GridCore(task, 4, seed=3)
        obs = core.reset()
        loaded.begin_episodes(core, np.arange(4))
        if isinstance(agent, HierarchicalAgent):
            agent.begin_episodes(core, np.arange(4))
        assert np.array_equal(agent.act(obs, core), loaded.act(obs, core))
        with pytest.raises(CheckpointLayoutError, match=r"map_shape: \[18, 18\] in checkpoint, \[50, 50\]"):
            load_agent(path, TaskConfig(map="mahan", global_pool=5))
        with pytest.raises(CheckpointLayoutError, match="observation 'local'"):
            load_agent(path, TaskConfig(map="urban", local_size=9))


def test_agents_name_their_learners_busiest_first():
    hierarchy = make_agent("hrgl")
    assert list(hierarchy.learners()) == ["low", "high"]
    assert hierarchy.learners()["low"] is hierarchy.low and hierarchy.learners()["high"] is hierarchy.high
    flat = make_agent("flat")
    assert list(flat.learners().values()) == [flat.dqn]
    assert isinstance(hierarchy, LearningAgent) and isinstance(flat, LearningAgent)
    assert not isinstance(RandomPolicy(), LearningAgent)


def test_option_bookkeeping_is_kept_per_state_and_released_with_it():
    agent = make_agent("hrl")
    train_core, eval_core = tiny_core(2), tiny_core(2)
    assert agent.option_state(train_core) is agent.option_state(train_core)
    released = weakref.ref(agent.option_state(eval_core))
    assert released() is not agent.option_state(train_core)
    del eval_core
    gc.collect()
    assert released() is None  # a finished evaluation core's bookkeeping goes with it
    assert agent.option_state(tiny_core(3)).n == 3


def test_hierarchy_config_rejects_bad_values():
    with pytest.raises(ValueError, match="unknown hierarchical method 'x'"):
        HierarchyConfig(method="x")
    with pytest.raises(ValueError, match="subgoal_horizon must be >= 1"):
        HierarchyConfig(subgoal_horizon=0)


def test_agents_do_not_care_which_env_produced_the_observation():
    agent = make_agent("hrl")
    core = tiny_core(2)
    obs = core.reset()
    agent.begin_episodes(core, np.arange(2))
    obs = dict(obs, vehicle=np.zeros((2, 13), dtype=np.float32))  # the MuJoCo variant's extra key
    assert agent.act(obs, core).shape == (2,)
    spec = ObsSpec.from_obs(obs)
    assert "vehicle" in spec.names and "vehicle" not in agent.high_spec.names + agent.low_spec.names


def count_decisions(agent) -> list[int]:
    """Wrap the agent's high level so each call records how many envs it decided for."""
    calls: list[int] = []
    original = agent.high.act

    def counting(obs, explore, mask=None, bias=None):
        calls.append(len(obs["position"]))
        return original(obs, explore, mask, bias=bias)

    agent.high.act = counting
    return calls


def test_evaluation_re_decides_on_arrival_or_after_k_steps_without_observe():
    agent = make_agent("hrl", subgoal_horizon=3)
    calls = count_decisions(agent)
    log = run_episodes(agent, tiny_core(1), 1)
    steps = int(log.records[0]["steps"])
    assert sum(calls) >= steps // 3  # a decision at least every k = 3 steps


# --- HRGL's dynamic goal ----------------------------------------------------------------------------------

def test_the_dynamic_goal_lies_in_the_uncovered_component_it_was_drawn_from():
    # A C-shaped uncovered component on the 4x5 global grid: its centroid (1.5, 1.67) falls in the C's hole,
    # and so do its floor (1, 1) and its rounding (2, 2). The goal must be a block that holds targets.
    agent = make_agent("hrgl")
    targets = np.zeros(agent.subgoals.global_shape, dtype=np.float32)
    targets[0, :] = targets[3, :] = 0.5
    targets[1:3, 0] = 0.5
    block = agent.dynamic_goal_block(targets, cell=0)
    assert block is not None
    row, col = divmod(block, agent.subgoals.global_shape[1])
    assert targets[row, col] > 0, (row, col)
    # Of the component's blocks, the one nearest the centroid (ties: row-major order).
    assert (row, col) == (0, 2)
    assert agent.dynamic_goal_block(np.zeros_like(targets), cell=0) is None


def test_target_landmarks_outlive_the_episode_and_serve_every_core():
    # HIGL keeps one novelty queue for the whole run. Before, each env's queue was cleared when its episode
    # began, and a new core (every evaluation) started with empty queues, so greedy evaluation never planned
    # over a target landmark.
    agent = make_agent("hrgl")
    train(agent, TINY_TASK, TrainConfig(total_env_steps=1200, num_envs=4, eval_every=10_000, eval_episodes=1),
          gmap=parse_map_text(TINY))
    core = tiny_core(2, seed=5)
    core.reset()
    agent.begin_episodes(core, np.arange(2))
    coverage_count = len(agent._coverage_landmarks)
    queued = agent._target_queue.cells
    assert len(queued) > 0
    # The queue holds target cells only, and training's offers reached it from every env.
    assert core.coverage.targets[0, core.coverage.layout.flat_to_padded(queued)].all()
    for env in range(2):
        targets = agent.current_landmarks(core, env)[coverage_count:]
        # Only landmarks whose block still holds uncovered targets in this env's episode are planned over,
        # best first, at most target_landmarks of them.
        open_blocks = core.coverage.uncovered_blocks(env)
        expected = queued[open_blocks[queued]][: agent.config.landmarks.target_landmarks]
        assert len(expected) > 0 and targets.tolist() == expected.tolist(), env


def test_intra_option_transitions_start_at_every_intermediate_state_by_hand():
    agent = make_agent("hrl", subgoal_horizon=3, intra_option=True)
    core = tiny_core()
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    ctx = agent.option_state(core)
    far = core.map.shape[1] * 7 + 9  # far away: the option times out at k = 3
    agent.act(obs, core, explore=True)
    ctx.subgoal[0], ctx.returning[0] = far, False
    gamma = agent.high.config.gamma
    rewards, positions = [], []
    for step in range(3):
        allowed = core.action_masks()[0]
        move = next(int(a) for a in (Action.NORTH, Action.EAST, Action.SOUTH, Action.WEST) if allowed[int(a)])
        actions = np.array([move])  # moves: s_1, s_2, s_3 are different cells
        ctx.scripted[0] = False
        before = {k: v.copy() for k, v in obs.items()}
        result = core.step(actions)
        rewards.append(float(result.reward[0]))
        obs = core.observe()
        positions.append(obs["position"][0].copy())
        agent.observe(before, actions, result, obs, core)
        if step < 2:
            agent.act(obs, core, explore=True)
            ctx.subgoal[0] = far
    replay = agent.high.replay
    assert replay.size == 3  # the option's own transition, then one from each of its 2 intermediate states
    r0, r1, r2 = rewards
    np.testing.assert_allclose(replay.reward[:3], [r0 + gamma * r1 + gamma ** 2 * r2, r1 + gamma * r2, r2])
    np.testing.assert_allclose(replay.discount[:3], [gamma ** 3, gamma ** 2, gamma])
    # s_1 and s_2 are the states after the first and second step; every transition ends in s_3, same subgoal.
    np.testing.assert_allclose(replay.obs["position"][1:3], positions[:2])
    np.testing.assert_allclose(replay.next_obs["position"][:3], [positions[2]] * 3)
    assert not np.allclose(positions[0], positions[1])
    assert len(set(replay.action[:3].tolist())) == 1
    assert agent.high.env_steps == 1  # the extra transitions are not counted as new experience
    assert np.isnan(agent._pseudo_side[1:3]).all()
