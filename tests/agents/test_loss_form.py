"""The two forms of ACHMP's and HRGL's hinge terms (``loss_form``): on Q through the TD loss, or on the choice."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from hrgl_bench.agents.dqn.networks import flatten_obs
from hrgl_bench.agents.hierarchy.config import HierarchyConfig
from hrgl_bench.experiment.budget import TrainConfig
from hrgl_bench.experiment.train import train
from hrgl_bench.maps.loader import parse_map_text
from tests.agents.test_hierarchy import TINY, TINY_TASK, make_agent, tiny_core


def trained(base: str, **extra):
    agent = make_agent(base, loss_form="selection", lambda_adj=0.5, lambda_lm=0.25, **extra)
    train(agent, TINY_TASK, TrainConfig(total_env_steps=800, num_envs=4, eval_every=10_000, eval_episodes=1),
          gmap=parse_map_text(TINY))
    assert agent.adjacency.epochs_trained > 0
    return agent


def hinge(psi_from: torch.Tensor, psi_to: torch.Tensor, eps: float) -> np.ndarray:
    """max(0, ||a - b|| - eps) by broadcasting, written out apart from the package's pairwise helper."""
    diff = psi_from[:, None, :] - psi_to[None, :, :]
    return np.maximum(np.sqrt((diff.numpy() ** 2).sum(-1)) - eps, 0.0)


def test_the_selection_penalty_is_the_weighted_hinge_and_leaves_landing_free():
    agent = trained("hrgl")
    position = np.array([[0.0, 0.0], [0.5, 0.5]], dtype=np.float32)
    pseudo = np.array([[np.nan, np.nan], [1.0, 1.0]], dtype=np.float32)
    with torch.no_grad():
        psi = agent.adjacency.network(torch.from_numpy(position))
        psi_pseudo = agent.adjacency.network(torch.from_numpy(pseudo[1:]))
        psi_g = agent.adjacency.network(torch.from_numpy(agent._subgoal_rc / agent._norm))
    eps = agent.adjacency.epsilon
    expected = 0.5 * hinge(psi, psi_g, eps)
    expected[1] += 0.25 * hinge(psi_pseudo, psi_g, eps)[0]
    bias = agent._selection_bias({"position": position}, pseudo)
    np.testing.assert_allclose(bias[:, :-1], -expected, rtol=1e-5, atol=1e-6)
    assert (bias[:, -1] == 0).all() and bias.shape == (2, agent.subgoals.num_actions)


def test_the_greedy_choice_maximises_q_minus_the_penalty():
    agent = trained("achmp")
    core = tiny_core()
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    high_obs = {k: obs[k][:1] for k in agent.high_spec.names}
    mask = agent.decision_mask(core.pos[:1])
    q = agent.high.q_values(high_obs).numpy()
    scores = np.where(mask, q + agent._selection_bias(high_obs, None), -np.inf)
    agent.act(obs, core)
    chosen = agent.option_state(core).hl_action[0]
    assert chosen == int(np.argmax(scores))


def test_the_selection_form_keeps_q_a_pure_td_estimate_and_biases_only_the_target_argmax():
    agent = trained("achmp")
    batch = agent.high.sample_batch(64)
    torch.manual_seed(0)
    metrics = agent.high.update(batch, agent._reported_losses, agent._argmax_bias)
    assert metrics["loss_total"] == pytest.approx(metrics["loss_td"])
    assert metrics["loss_adj"] >= 0.0  # still reported, without gradient
    # The target: Q_target(s', argmax(Q_online(s') - penalty(s'))), by hand.
    dqn = agent.high
    with torch.no_grad():
        x = flatten_obs(batch.next_obs, dqn.spec, dqn.device)
        online = dqn.online(x) + agent._argmax_bias(batch)
        if batch.next_mask is not None:
            online = online.masked_fill(~batch.next_mask, float("-inf"))
        best = online.argmax(1, keepdim=True)
        expected = batch.reward + batch.discount * (1 - batch.done) * dqn.target(x).gather(1, best).squeeze(1)
    torch.testing.assert_close(dqn.td_target(batch, agent._argmax_bias(batch)), expected)
    # The bias really moves some argmax, or the test above would not tell the forms apart.
    plain = dqn.online(x).masked_fill(~batch.next_mask, float("-inf")) if batch.next_mask is not None else dqn.online(x)
    assert (plain.argmax(1) != online.argmax(1)).any()


def test_td_target_bias_flips_the_double_dqn_argmax_by_hand():
    dqn = trained("achmp").high
    batch = dqn.sample_batch(1)
    batch = dataclasses.replace(batch, next_mask=None)  # every action allowed in s': only the bias decides
    with torch.no_grad():
        x = flatten_obs(batch.next_obs, dqn.spec, dqn.device)
        q_online, q_target = dqn.online(x)[0], dqn.target(x)[0]
    top = int(q_online.argmax())
    bias = torch.zeros(1, len(q_online))
    bias[0, top] = -1e6  # the penalty rules the greedy action out
    runner_up = int(torch.topk(q_online, 2).indices[1])
    expected = batch.reward[0] + batch.discount[0] * (1 - batch.done[0]) * q_target[runner_up]
    assert float(dqn.td_target(batch, bias)[0]) == pytest.approx(float(expected), rel=1e-6)
    unbiased = batch.reward[0] + batch.discount[0] * (1 - batch.done[0]) * q_target[top]
    assert float(dqn.td_target(batch)[0]) == pytest.approx(float(unbiased), rel=1e-6)


def test_selection_needs_the_psi_space_landmark_hinge():
    with pytest.raises(ValueError, match="loss_space = 'psi'"):
        HierarchyConfig(method="hrgl", loss_form="selection",
                        landmarks=HierarchyConfig().landmarks.__class__(loss_space="cell"))
    assert not HierarchyConfig(method="hrl", loss_form="selection").selection_penalty
    assert not HierarchyConfig(method="achmp", loss_form="selection", adjacency_mode="hard").selection_penalty
    assert HierarchyConfig(method="achmp", loss_form="selection").selection_penalty
