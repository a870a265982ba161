"""Values pinned by hand, never read back from the code: the reward constants (against the README and uavSim),
``evaluate.summarise``, and the high level's loss composition ``L_TD + lambda_adj L_adj + lambda_lm L_lm``."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
import torch

from hrgl_bench.agents.hierarchy.adjacency import adjacency_loss, policy_weighted_hinge
from hrgl_bench.agents.hierarchy.landmarks import landmark_loss
from hrgl_bench.envs.config import Action, RewardConfig, TaskConfig
from hrgl_bench.envs.grid.env import GridCoverageEnv
from hrgl_bench.experiment.evaluate import EpisodeLog, summarise
from hrgl_bench.maps.loader import parse_map_text

README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")

# uavSim's constants (Theile et al. 2020), written out here, not read from RewardConfig.
COVERAGE, STEP, BLOCKED, CRASH = 0.4, -0.2, -1.0, -150.0


def _number(text: str) -> float:
    return float(text.replace("−", "-").replace("+", ""))


def test_the_readme_states_uavsims_reward_constants():
    line = next(line for line in README.splitlines() if line.startswith("* **Reward**"))
    rest = README[README.index(line):].split("\n*", 1)[0]
    found = dict((what, _number(value)) for value, what in re.findall(
        r"([+−-]\d+(?:\.\d+)?) (per newly covered|per step that does not end landed|per safety activation|when "
        r"the battery empties)", rest.replace("\n", " ")))
    assert found == {"per newly covered": COVERAGE, "per step that does not end landed": STEP,
                     "per safety activation": BLOCKED, "when the battery empties": CRASH}


def test_reward_defaults_are_uavsims():
    assert (RewardConfig().coverage, RewardConfig().step, RewardConfig().blocked, RewardConfig().crash) == (
        COVERAGE, STEP, BLOCKED, CRASH)


def _tiny_env(battery: int) -> GridCoverageEnv:
    # 2x3: the landing pad at (0, 0), targets at (0, 1) and (0, 2); the default 5x5 camera sees the whole map.
    gmap = parse_map_text("LTT\n...\n", "tiny")
    return GridCoverageEnv(TaskConfig(map="tiny", battery_range=(battery, battery), global_pool=3), gmap=gmap)


def test_the_env_pays_the_constants_by_hand():
    env = _tiny_env(3)
    env.reset(seed=0)
    _, reward, *_ = env.step(Action.EAST)  # two new targets, a step not landed
    assert reward == pytest.approx(2 * 0.4 - 0.2)
    _, reward, *_ = env.step(Action.NORTH)  # off the map: refused, nothing new
    assert reward == pytest.approx(-1.0 - 0.2)
    _, reward, terminated, _, info = env.step(Action.HOVER)  # the last unit: the battery empties, not landed
    assert terminated and info["crashed"] and reward == pytest.approx(-0.2 - 150.0)
    assert info["return"] == pytest.approx(0.6 - 1.2 - 150.2)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(Action.LAND)  # landing ends the episode with no step penalty
    assert terminated and info["landed"] and reward == 0.0
    env.reset(seed=0)
    env.step(Action.SOUTH)
    _, reward, *_ = env.step(Action.LAND)  # landing off the pad: refused; both targets were seen from (1, 0)
    assert reward == pytest.approx(-1.0 - 0.2)


def test_summarise_by_hand():
    # Three episodes; milestones 0.5 and 0.9; the max-steps rule counts a miss as 100 steps.
    log = EpisodeLog(records=[
        {"coverage": 0.6, "landed": True, "crashed": False, "cral": 0.6, "steps": 40, "return": 5.0,
         "steps_to_0.50": 30, "steps_to_0.90": -1},
        {"coverage": 0.95, "landed": False, "crashed": True, "cral": 0.0, "steps": 100, "return": -140.0,
         "steps_to_0.50": 20, "steps_to_0.90": 80},
        {"coverage": 0.1, "landed": False, "crashed": True, "cral": 0.0, "steps": 60, "return": -151.0,
         "steps_to_0.50": -1, "steps_to_0.90": -1},
    ])
    out = summarise(log, (0.5, 0.9), 100)
    assert out["coverage"] == pytest.approx((0.6 + 0.95 + 0.1) / 3)
    assert out["landed"] == pytest.approx(1 / 3) and out["crashed"] == pytest.approx(2 / 3)
    assert out["cral"] == pytest.approx(0.2) and out["steps"] == pytest.approx(200 / 3)
    assert out["return"] == pytest.approx((5 - 140 - 151) / 3)
    assert out["arrival_0.50"] == pytest.approx(2 / 3) and out["steps_to_0.50"] == pytest.approx((30 + 20 + 100) / 3)
    assert out["arrival_0.90"] == pytest.approx(1 / 3) and out["steps_to_0.90"] == pytest.approx((100 + 80 + 100) / 3)


# --- the loss terms, from hand-computed values --------------------------------------------------------------------
# One state, actions (g0, g1, land), tau = 1, Q = (0, ln 3, 0): pi = (1, 3, 1) / 5 over all three actions.
Q = torch.tensor([[0.0, math.log(3.0), 0.0]])
PI = (0.2, 0.6, 0.2)


def test_policy_weighted_hinge_by_hand():
    distances = torch.tensor([[3.0, 1.0]])  # to g0 and g1; land carries no penalty
    # eps = 1.5: penalties (1.5, 0): L = 0.2 * 1.5
    assert float(policy_weighted_hinge(Q, 1.0, distances, 1.5)) == pytest.approx(0.3)
    # Masking g1 out of the softmax: pi = (0.5, 0, 0.5): L = 0.5 * 1.5
    mask = torch.tensor([[True, False, True]])
    assert float(policy_weighted_hinge(Q, 1.0, distances, 1.5, mask)) == pytest.approx(0.75)
    # tau = 2 flattens pi: pi = (1, sqrt 3, 1) / (2 + sqrt 3)
    assert float(policy_weighted_hinge(Q, 2.0, distances, 1.5)) == pytest.approx(1.5 / (2 + math.sqrt(3)))


def test_adjacency_and_landmark_losses_by_hand():
    psi_s = torch.tensor([[0.0, 0.0]])
    psi_g = torch.tensor([[3.0, 4.0], [0.0, 1.0]])  # distances 5 and 1
    assert float(adjacency_loss(Q, 1.0, psi_s, psi_g, 1.1)) == pytest.approx(0.2 * (5 - 1.1))
    psi_pseudo = torch.tensor([[0.0, 4.0]])  # distances 3 and 3
    assert float(landmark_loss(Q, 1.0, psi_pseudo, psi_g, 1.1)) == pytest.approx((0.2 + 0.6) * (3 - 1.1))
    # The squared-cell variant: pseudo (0, 0); subgoal cells (0, 2), (1, 1): squared distances 4, 2; margin 1.
    cells = landmark_loss(Q, 1.0, None, None, 1.0, space="cell", pseudo_cells=torch.tensor([[0.0, 0.0]]),
                          subgoal_cells=torch.tensor([[0.0, 2.0], [1.0, 1.0]]))
    assert float(cells) == pytest.approx(0.2 * 3 + 0.6 * 1)


def test_the_gradient_reaches_q_only_and_scales_with_lambda():
    q = Q.clone().requires_grad_(True)
    psi_s = torch.zeros(1, 2, requires_grad=True)
    psi_g = torch.tensor([[3.0, 4.0], [0.0, 1.0]], requires_grad=True)
    for lam in (0.0, 0.02, 1.0):
        q.grad = None
        (lam * adjacency_loss(q, 1.0, psi_s, psi_g, 1.1)).backward()
        # dL/dQ_a = pi_a (p_a - sum_b pi_b p_b), p = (3.9, 0, 0) over (g0, g1, land): E[p] = 0.78
        expected = [lam * PI[0] * (3.9 - 0.78), lam * PI[1] * (0 - 0.78), lam * PI[2] * (0 - 0.78)]
        assert q.grad[0].tolist() == pytest.approx(expected, abs=1e-6)
    assert psi_s.grad is None and psi_g.grad is None


def test_the_high_levels_total_loss_is_td_plus_lambda_weighted_terms(monkeypatch):
    """``DoubleDQN.update`` adds the hierarchy's extra loss to L_TD, and the hierarchy's extra loss is
    ``lambda_adj L_adj + lambda_lm L_lm``: checked by swapping in terms of known value."""
    from hrgl_bench.agents.hierarchy import agent as hierarchy

    calls = {}

    def fake_adjacency(q, tau, psi_s, psi_g, eps, valid):
        calls["adj"] = True
        return q.sum() * 0 + 3.0

    def fake_landmark(self, q, pseudo, psi_g, tau, eps, valid):
        calls["lm"] = True
        return q.sum() * 0 + 5.0

    monkeypatch.setattr(hierarchy.adj, "adjacency_loss", fake_adjacency)
    monkeypatch.setattr(hierarchy.HierarchicalAgent, "_landmark_loss", fake_landmark)
    agent = _hrgl_agent(lambda_adj=0.25, lambda_lm=0.5)
    batch, q_all = _high_batch(agent)
    monkeypatch.setattr(agent, "_psi_ready", lambda: True)
    total, metrics = agent._high_extra_loss(batch, q_all)
    assert calls == {"adj": True, "lm": True}
    assert float(total.detach()) == pytest.approx(0.25 * 3.0 + 0.5 * 5.0)
    assert metrics["loss_adj"] == 3.0 and metrics["loss_lm"] == 5.0
    off = _hrgl_agent(lambda_adj=0.0, lambda_lm=0.0)
    batch, q_all = _high_batch(off)
    monkeypatch.setattr(off, "_psi_ready", lambda: True)
    assert float(off._high_extra_loss(batch, q_all)[0].detach()) == 0.0


def test_the_dqn_update_adds_the_extra_loss_to_l_td():
    from tests.agents.test_dqn_core import TINY, run_training

    agent, _ = run_training(TINY, 6)
    metrics = agent.update(agent.sample_batch(), lambda batch, q: (q.sum() * 0 + 7.0, {"loss_extra": 7.0}))
    assert metrics["loss_total"] == pytest.approx(metrics["loss_td"] + 7.0) and metrics["loss_extra"] == 7.0


def _hrgl_agent(**params):
    from hrgl_bench.agents.factory import build_agent, method_config

    task = TaskConfig(map="urban", battery_range=(50, 100), global_pool=3)
    return build_agent("hrgl", method_config("hrgl", params, 0), task, 0)


def _high_batch(agent):
    """A batch of two high-level transitions with pseudo-landmarks stored beside them."""
    from hrgl_bench.envs.grid.core import GridCore

    core = GridCore(TaskConfig(map="urban", battery_range=(50, 100), global_pool=3), 2, seed=0)
    obs = {k: torch.from_numpy(v.copy()) for k, v in core.reset().items()}
    indices = torch.tensor([0, 1])
    agent._pseudo_side[:2] = 0.5

    class Batch:
        pass

    batch = Batch()
    batch.obs, batch.indices = obs, indices.numpy()
    q_all = torch.zeros(2, agent.subgoals.num_actions, requires_grad=True)
    return batch, q_all
