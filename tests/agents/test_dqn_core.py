"""The shared DDQN learning core: specs, replay, exploration and Double-DQN updates (agent checkpoints:
tests/agents/test_hierarchy.py, the job's one format).

Everything runs on tiny networks and hand-made data so the whole file stays well under the test
budget, and every test is seeded so it fails the same way twice.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hrgl_bench.agents.dqn.exploration import (
    LinearSchedule,
    boltzmann_actions,
    boltzmann_probs,
    epsilon_greedy_actions,
    greedy_actions,
)
from hrgl_bench.agents.dqn.learner import DoubleDQN, DQNConfig
from hrgl_bench.agents.dqn.networks import KeySpec, ObsSpec, QNetwork, flatten_obs
from hrgl_bench.agents.dqn.replay import ReplayBuffer
from hrgl_bench.compute import configure_torch

NUM_ACTIONS = 5
TINY = DQNConfig(hidden_sizes=(16,), batch_size=8, buffer_size=64, learning_starts=8, train_every=2, seed=3)


@pytest.fixture(autouse=True)
def _single_thread():
    """Bit-exact comparisons assume a fixed thread count; restore the caller's afterwards."""
    previous = torch.get_num_threads()
    configure_torch(1)
    yield
    torch.set_num_threads(previous)
    torch.set_flush_denormal(False)


def env_like_obs(rng: np.random.Generator, n: int, local: int = 5, global_hw: tuple[int, int] = (2, 2)) -> dict:
    """A scaled-down version of the env's batched observation, with the MuJoCo-only key too."""
    return {
        "local": (rng.random((n, 4, local, local)) < 0.3).astype(np.uint8),
        "global": rng.random((n, 5, *global_hw), dtype=np.float32),
        "battery": rng.random((n, 1), dtype=np.float32),
        "position": rng.random((n, 2), dtype=np.float32),
        "vehicle": rng.random((n, 7), dtype=np.float32),
    }


AGENT_KEYS = ("local", "global", "battery", "position")


def make_agent(config: DQNConfig = TINY, global_hw: tuple[int, int] = (2, 2), actions: int = NUM_ACTIONS):
    spec = ObsSpec.from_obs(env_like_obs(np.random.default_rng(0), 1, global_hw=global_hw), keys=AGENT_KEYS)
    return DoubleDQN(spec, actions, config)


def fill(agent: DoubleDQN, rows: int, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    agent.observe(
        env_like_obs(rng, rows),
        rng.integers(0, agent.num_actions, rows),
        rng.normal(size=rows).astype(np.float32),
        env_like_obs(rng, rows),
        rng.random(rows) < 0.2,
    )


def weights(agent: DoubleDQN) -> list[torch.Tensor]:
    return [p.detach().clone() for p in (*agent.online.parameters(), *agent.target.parameters())]


def assert_bit_identical(a: list[torch.Tensor], b: list[torch.Tensor]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x, y)


# ----------------------------------------------------------------------------- specs and flattening


def test_obs_spec_is_order_independent_and_describes_itself():
    rng = np.random.default_rng(0)
    obs = env_like_obs(rng, 3)
    reversed_obs = dict(reversed(list(obs.items())))
    spec = ObsSpec.from_obs(obs, keys=AGENT_KEYS)
    assert spec == ObsSpec.from_obs(reversed_obs, keys=tuple(reversed(AGENT_KEYS)))
    assert spec.names == ("battery", "global", "local", "position")
    assert spec.flat_dim == 1 + 5 * 2 * 2 + 4 * 5 * 5 + 2
    assert "local: uint8 (4, 5, 5)" in spec.describe()
    assert ObsSpec.from_dict(spec.to_dict()) == spec
    with_goal = spec.with_key("subgoal", (2,))
    assert with_goal.names[-1] == "subgoal" and with_goal["subgoal"] == KeySpec("subgoal", (2,), "float32")


def test_flatten_obs_concatenates_in_spec_order_and_converts_uint8():
    rng = np.random.default_rng(0)
    obs = env_like_obs(rng, 4)
    spec = ObsSpec.from_obs(obs, keys=AGENT_KEYS)
    flat = flatten_obs(obs, spec)
    assert flat.dtype == torch.float32 and flat.shape == (4, spec.flat_dim)
    expected = np.concatenate([obs[k].reshape(4, -1).astype(np.float32) for k in spec.names], axis=1)
    np.testing.assert_array_equal(flat.numpy(), expected)
    # A lone float32 key is a view of the env's array: no copy on the acting path.
    position = ObsSpec.from_obs(obs, keys=("position",))
    assert np.shares_memory(flatten_obs(obs, position).numpy(), obs["position"])
    # Read-only arrays (e.g. views an env protects) work too, without torch's non-writable warning.
    obs["position"].setflags(write=False)
    np.testing.assert_array_equal(flatten_obs(obs, position).numpy(), obs["position"])


def test_flatten_obs_names_the_bad_key():
    rng = np.random.default_rng(0)
    spec = ObsSpec.from_obs(env_like_obs(rng, 2), keys=AGENT_KEYS)
    bigger = env_like_obs(rng, 2, global_hw=(3, 3))
    with pytest.raises(ValueError, match="'global'"):
        flatten_obs(bigger, spec)
    with pytest.raises(KeyError, match="'battery'"):
        flatten_obs({k: v for k, v in bigger.items() if k != "battery"}, spec)


def test_conv_encoder_reads_maps_from_the_flat_vector():
    rng = np.random.default_rng(0)
    obs = env_like_obs(rng, 3)
    spec = ObsSpec.from_obs(obs, keys=AGENT_KEYS)
    torch.manual_seed(0)
    net = QNetwork(spec, NUM_ACTIONS, hidden_sizes=(8,), encoder="conv", conv_channels=(4, 4))
    assert set(net.convs) == {"local", "global"}
    q = net(flatten_obs(obs, spec))
    assert q.shape == (3, NUM_ACTIONS)
    q.sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in net.convs.parameters())


# ----------------------------------------------------------------------------- replay


def test_replay_add_sample_shapes_and_dtypes():
    rng = np.random.default_rng(0)
    spec = ObsSpec.from_obs(env_like_obs(rng, 1), keys=AGENT_KEYS)
    buffer = ReplayBuffer(spec, capacity=10)
    buffer.add_batch(env_like_obs(rng, 6), np.arange(6), np.ones(6), env_like_obs(rng, 6), np.zeros(6, bool), 0.9)
    assert len(buffer) == 6 and buffer.pos == 6
    assert buffer.obs["local"].dtype == np.uint8 and buffer.obs["global"].dtype == np.float32
    batch = buffer.sample(7, np.random.default_rng(1))
    assert len(batch) == 7
    assert batch.obs["local"].dtype == torch.uint8 and batch.obs["local"].shape == (7, 4, 5, 5)
    assert batch.next_obs["global"].dtype == torch.float32 and batch.next_obs["global"].shape == (7, 5, 2, 2)
    assert "vehicle" not in batch.obs
    assert batch.action.dtype == torch.int64 and batch.reward.dtype == torch.float32
    assert batch.done.dtype == torch.float32 and batch.discount.dtype == torch.float32
    assert torch.all(batch.discount == torch.tensor(0.9))
    assert torch.equal(batch.action, torch.from_numpy(batch.indices))  # row i stored action i


def test_replay_overwrites_oldest_rows_circularly():
    spec = ObsSpec((KeySpec("x", (1,), "float32"),))
    buffer = ReplayBuffer(spec, capacity=5)

    def add(ids: np.ndarray) -> None:
        x = {"x": ids[:, None].astype(np.float32)}
        buffer.add_batch(x, ids, ids.astype(np.float32), x, np.zeros(len(ids), bool), np.full(len(ids), 0.5))

    add(np.arange(3))
    add(np.arange(3, 7))  # wraps: rows 0, 1 now hold 5, 6
    assert len(buffer) == 5 and buffer.pos == 2
    np.testing.assert_array_equal(buffer.action, [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(buffer.obs["x"][:, 0], [5, 6, 2, 3, 4])
    add(np.arange(10, 22))  # more rows than capacity: only the newest 5 survive, in order
    assert sorted(buffer.action.tolist()) == list(range(17, 22))
    assert buffer.action[(buffer.pos - 1) % 5] == 21


def test_replay_next_rows_are_where_the_next_adds_land():
    spec = ObsSpec((KeySpec("x", (1,), "float32"),))
    buffer = ReplayBuffer(spec, capacity=5)
    for ids in (np.arange(3), np.arange(3, 7), np.arange(7, 8)):
        rows = buffer.next_rows(len(ids))
        x = {"x": ids[:, None].astype(np.float32)}
        buffer.add_batch(x, ids, ids.astype(np.float32), x, np.zeros(len(ids), bool), np.full(len(ids), 0.5))
        np.testing.assert_array_equal(buffer.action[rows], ids)
    np.testing.assert_array_equal(buffer.next_rows(4), [3, 4, 0, 1])


def test_replay_refuses_lossy_casts_and_round_trips_state():
    rng = np.random.default_rng(0)
    spec = ObsSpec.from_obs(env_like_obs(rng, 1), keys=AGENT_KEYS)
    buffer = ReplayBuffer(spec, capacity=8)
    bad = env_like_obs(rng, 2)
    bad["local"] = bad["local"].astype(np.float32)
    with pytest.raises(TypeError, match="'local'"):
        buffer.add_batch(bad, [0, 1], [0, 0], bad, [False, False], 1.0)
    buffer.add_batch(env_like_obs(rng, 11), np.arange(11), np.arange(11), env_like_obs(rng, 11), np.ones(11), 1.0)
    clone = ReplayBuffer(spec, capacity=8)
    clone.load_state_dict(buffer.state_dict())
    assert (clone.pos, clone.size) == (buffer.pos, buffer.size)
    for name in spec.names:
        np.testing.assert_array_equal(clone.obs[name], buffer.obs[name])
        np.testing.assert_array_equal(clone.next_obs[name], buffer.next_obs[name])
    np.testing.assert_array_equal(clone.action, buffer.action)


# ----------------------------------------------------------------------------- exploration


def test_boltzmann_matches_softmax_and_respects_the_mask():
    q = torch.tensor([1.0, 1.2, 0.9, 0.5]).repeat(40_000, 1)
    generator = torch.Generator().manual_seed(0)
    temperature = 0.1
    expected = torch.softmax(q[0] / temperature, dim=0)
    counts = torch.bincount(boltzmann_actions(q, temperature, generator), minlength=4).double() / len(q)
    assert torch.allclose(counts, expected.double(), atol=0.01)

    mask = torch.tensor([True, False, True, True]).repeat(len(q), 1)
    probs = boltzmann_probs(q, temperature, mask)
    assert torch.all(probs[:, 1] == 0)
    assert torch.allclose(probs[0], torch.softmax(q[0, [0, 2, 3]] / temperature, dim=0)[[0, 0, 1, 2]] * mask[0])
    picks = boltzmann_actions(q, temperature, generator, mask)
    assert not torch.any(picks == 1)
    masked_expected = torch.softmax(q[0, [0, 2, 3]] / temperature, dim=0).double()
    masked_counts = torch.bincount(picks, minlength=4).double()[[0, 2, 3]] / len(q)
    assert torch.allclose(masked_counts, masked_expected, atol=0.01)
    with pytest.raises(ValueError, match="no valid action"):
        boltzmann_actions(q[:2], temperature, generator, torch.zeros(2, 4, dtype=torch.bool))


def test_epsilon_schedule_and_epsilon_greedy():
    schedule = LinearSchedule(start=1.0, end=0.1, duration=100)
    assert schedule(0) == 1.0 and schedule(50) == pytest.approx(0.55)
    assert schedule(100) == 0.1 and schedule(10_000) == 0.1

    q = torch.tensor([0.0, 3.0, 1.0, 2.0]).repeat(20_000, 1)
    mask = torch.tensor([True, False, True, True]).repeat(len(q), 1)
    generator = torch.Generator().manual_seed(0)
    assert torch.all(epsilon_greedy_actions(q, 0.0, generator) == 1)
    assert torch.all(epsilon_greedy_actions(q, 0.0, generator, mask) == 3)
    uniform = torch.bincount(epsilon_greedy_actions(q, 1.0, generator, mask), minlength=4).double() / len(q)
    assert uniform[1] == 0 and torch.allclose(uniform[[0, 2, 3]], torch.full((3,), 1 / 3).double(), atol=0.015)
    mixed = torch.bincount(epsilon_greedy_actions(q, 0.3, generator), minlength=4).double() / len(q)
    assert mixed[1] == pytest.approx(0.7 + 0.3 / 4, abs=0.015)
    assert torch.all(greedy_actions(q, mask) == 3)

    agent = make_agent(DQNConfig(**{**TINY.to_dict(), "exploration": "epsilon", "epsilon_decay_steps": 10}))
    assert agent.epsilon == 1.0
    fill(agent, 5)
    assert agent.epsilon == pytest.approx(1.0 - 0.5 * 0.95)


def test_act_is_batched_masked_and_ignores_unknown_keys():
    agent = make_agent()
    obs = env_like_obs(np.random.default_rng(5), 64)
    greedy = agent.act(obs, explore=False)
    q = agent.q_values(obs)
    assert greedy.dtype == np.int64 and greedy.shape == (64,)
    np.testing.assert_array_equal(greedy, q.argmax(dim=1).numpy())
    mask = np.ones((64, NUM_ACTIONS), dtype=bool)
    mask[:, 0] = False
    mask[:32, 1:4] = False  # first half may only pick action 4
    explored = agent.act(obs, explore=True, mask=mask)
    assert np.all(explored != 0) and np.all(explored[:32] == 4)
    without_vehicle = {k: v for k, v in obs.items() if k != "vehicle"}
    np.testing.assert_array_equal(agent.act(without_vehicle, explore=False), greedy)


# ----------------------------------------------------------------------------- Double DQN


def linear_agent(gamma: float = 0.9) -> DoubleDQN:
    """Q(s) = W s + b, with weights set by hand so targets can be computed on paper."""
    spec = ObsSpec((KeySpec("s", (2,), "float32"),))
    agent = DoubleDQN(spec, 2, DQNConfig(hidden_sizes=(), gamma=gamma, tau=0.1, buffer_size=8, seed=0))
    with torch.no_grad():
        online, target = agent.online.head[0], agent.target.head[0]
        online.weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 2.0]]))
        online.bias.zero_()
        target.weight.copy_(torch.tensor([[5.0, 0.0], [0.0, 1.0]]))
        target.bias.copy_(torch.tensor([0.0, 0.5]))
    return agent


def test_double_dqn_target_matches_hand_formula():
    agent = linear_agent()
    # next states: [1, 1] -> online Q = [1, 2], argmax 1; target Q = [5, 1.5]: Double DQN takes 1.5
    # (vanilla DQN would take max = 5). [3, 0] -> online [3, 0], argmax 0; target [15, 0.5] -> 15.
    next_s = np.array([[1.0, 1.0], [3.0, 0.0], [1.0, 1.0]], np.float32)
    reward = np.array([1.0, -1.0, 2.0], np.float32)
    done = np.array([False, False, True])
    discount = np.array([0.9, 0.9**3, 0.9], np.float32)  # middle row: a 3-step SMDP transition
    agent.observe({"s": np.zeros_like(next_s)}, [0, 1, 0], reward, {"s": next_s}, done, discount)
    batch = agent.replay.get(np.arange(3))
    expected = torch.tensor([1.0 + 0.9 * 1.5, -1.0 + 0.9**3 * 15.0, 2.0])
    assert torch.allclose(agent.td_target(batch), expected)


def test_soft_update_formula():
    agent = linear_agent()
    online = [p.detach().clone() for p in agent.online.parameters()]
    before = [p.detach().clone() for p in agent.target.parameters()]
    agent.soft_update_target(0.1)
    for new, old, src in zip(agent.target.parameters(), before, online, strict=True):
        assert torch.allclose(new, 0.9 * old + 0.1 * src, atol=1e-7, rtol=0)
    agent.soft_update_target(1.0)
    assert_bit_identical(list(agent.target.parameters()), list(agent.online.parameters()))


def test_extra_loss_hook_adds_to_the_td_gradient():
    def zero_loss(batch, q):
        assert q.requires_grad and q.shape == (len(batch), NUM_ACTIONS)
        return 0.0 * q.sum(), {"zero": 0.0}

    def push_action_zero(batch, q):
        loss = -q[:, 0].mean()
        return loss, {"push": loss.detach()}

    plain, zeroed, pushed = make_agent(), make_agent(), make_agent()
    for agent in (plain, zeroed, pushed):
        fill(agent, 32)
    batch = plain.sample_batch()
    plain_metrics = plain.update(batch)
    zero_metrics = zeroed.update(batch, zero_loss)
    push_metrics = pushed.update(batch, push_action_zero)
    assert_bit_identical(weights(plain), weights(zeroed))
    assert zero_metrics["zero"] == 0.0 and zero_metrics["loss_td"] == plain_metrics["loss_td"]
    assert push_metrics["loss_total"] == pytest.approx(push_metrics["loss_td"] + push_metrics["push"])
    assert push_metrics["grad_norm"] != plain_metrics["grad_norm"]
    assert any(not torch.equal(a, b) for a, b in zip(weights(plain), weights(pushed), strict=True))


def chain_transitions() -> tuple[dict, np.ndarray, np.ndarray, dict, np.ndarray]:
    """All (state, action) pairs of a 5-state chain: right moves on, left moves back (floor 0),
    entering state 4 pays 1 and terminates."""
    eye = np.eye(5, dtype=np.float32)
    state = np.repeat(np.arange(4), 2)
    action = np.tile([0, 1], 4)
    next_state = np.where(action == 1, state + 1, np.maximum(state - 1, 0))
    reward = (next_state == 4).astype(np.float32)
    return {"s": eye[state]}, action, reward, {"s": eye[next_state]}, next_state == 4


def test_tiny_dqn_learns_a_five_state_chain():
    obs, action, reward, next_obs, done = chain_transitions()
    config = DQNConfig(hidden_sizes=(32,), lr=3e-3, tau=0.1, batch_size=32, buffer_size=64, gamma=0.95, seed=0)
    agent = DoubleDQN(ObsSpec.from_obs(obs), 2, config)
    agent.observe(obs, action, reward, next_obs, done)
    for _ in range(400):
        agent.update(agent.sample_batch())
    q = agent.q_values({"s": np.eye(5, dtype=np.float32)[:4]}).numpy()
    values = 0.95 ** np.arange(3, -1, -1)  # optimal Q(s, right) = gamma ** (3 - s)
    assert np.all(q.argmax(axis=1) == 1)
    np.testing.assert_allclose(q[:, 1], values, atol=0.05)


def test_training_schedule_counts_transitions_over_all_envs():
    agent = make_agent()  # learning_starts 8, train_every 2
    fill(agent, 4)
    assert agent.maybe_update() is None
    fill(agent, 4)
    assert agent.maybe_update() is None  # exactly at learning_starts: no backlog burst
    fill(agent, 6)
    metrics = agent.maybe_update()
    assert metrics is not None and metrics["updates"] == 3 and agent.updates == 3
    assert agent.maybe_update() is None


def run_training(config: DQNConfig, iterations: int, agent: DoubleDQN | None = None, start: int = 0):
    """Acts, stores a synthetic transition stream and trains; the stream depends only on the step."""
    agent = agent if agent is not None else make_agent(config)
    actions = []
    for step in range(start, start + iterations):
        rng = np.random.default_rng(1000 + step)
        obs = env_like_obs(rng, 4)
        action = agent.act(obs, explore=True)
        actions.append(action)
        reward = (action == 2).astype(np.float32) - 0.2
        agent.observe(obs, action, reward, env_like_obs(rng, 4), rng.random(4) < 0.1)
        agent.maybe_update()
    return agent, np.stack(actions)


def test_identical_seeds_give_bit_identical_training():
    first, actions_a = run_training(TINY, 12)
    second, actions_b = run_training(TINY, 12)
    assert first.updates == second.updates > 0
    np.testing.assert_array_equal(actions_a, actions_b)
    assert_bit_identical(weights(first), weights(second))
    other, _ = run_training(DQNConfig(**{**TINY.to_dict(), "seed": 4}), 12)
    assert not torch.equal(weights(first)[0], weights(other)[0])


def test_config_documents_and_validates_itself():
    help_text = DQNConfig.help()
    assert set(help_text) == set(DQNConfig().to_dict()) and all(help_text.values())
    assert DQNConfig(hidden_sizes=[64, 64]).hidden_sizes == (64, 64)
    with pytest.raises(ValueError, match="gamma"):
        DQNConfig(gamma=1.5)

