"""ACHMP's adjacency network: losses against hand-computed numbers, the memory, training and evaluation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hrgl_bench.agents.hierarchy.adjacency import (
    AdjacencyConfig,
    AdjacencyMemory,
    AdjacencyNetwork,
    AdjacencyTrainer,
    adjacency_accuracy,
    adjacency_loss,
    adjacency_mask,
    contrastive_loss,
    normalised_coordinates,
)
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.loader import parse_map_text

# 9 x 9: a wall down column 4 with its only gap (the door) at the bottom row, far from the top rows.
WALL_MAP = "\n".join(["L...#...T"] + ["....#...."] * 7 + ["........."]) + "\n"
DOOR_K = 3  # positives: cells within 3 steps; every pair across the wall above row 7 is farther


def cell(row: int, col: int, width: int = 9) -> int:
    return row * width + col


@pytest.fixture(autouse=True)
def single_thread_torch():
    # Tiny MLPs on batches of 64 run several times faster on one thread than on contended cores.
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def random_walks(gmap: GridMap, n: int, steps: int, seed: int) -> np.ndarray:
    """``(n, steps)`` flat cells of 4-connected random walks from random free cells; blocked moves stay."""
    rng = np.random.default_rng(seed)
    h, w = gmap.shape
    free = ~gmap.blocked
    pos = rng.choice(np.flatnonzero(free), size=n)
    moves = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]])
    out = np.empty((n, steps), dtype=np.int64)
    for t in range(steps):
        out[:, t] = pos
        r, c = np.divmod(pos, w)
        move = moves[rng.integers(4, size=n)]
        nr, nc = np.clip(r + move[:, 0], 0, h - 1), np.clip(c + move[:, 1], 0, w - 1)
        pos = np.where(free[nr, nc], nr * w + nc, pos)
    return out


def reference_adjacency(trajectories: list[list[int]], num_cells: int, k: int) -> np.ndarray:
    adjacency = np.zeros((num_cells, num_cells), dtype=bool)
    for traj in trajectories:
        for a in range(len(traj)):
            for b in range(a + 1, min(a + k + 1, len(traj))):
                if traj[a] != traj[b]:
                    adjacency[traj[a], traj[b]] = adjacency[traj[b], traj[a]] = True
    return adjacency


@pytest.fixture(scope="module")
def wall_map() -> GridMap:
    return parse_map_text(WALL_MAP, validate=False)


@pytest.fixture(scope="module")
def trained_wall(wall_map: GridMap) -> AdjacencyTrainer:
    config = AdjacencyConfig(k_steps=DOOR_K, lr=1e-3, pairs_per_epoch=1024, pretrain_after_steps=0,
                             pretrain_epochs=40, seed=0)
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    trainer = AdjacencyTrainer(wall_map.shape, config)
    trainer.observe(random_walks(wall_map, 200, 40, seed=0), env_steps=8000)
    trainer.maybe_train(8000)
    torch.set_num_threads(previous)
    return trainer


# --- losses ---------------------------------------------------------------------------------------------------

def test_contrastive_loss_matches_hand_computed_values():
    d = torch.tensor([0.5, 1.5, 1.0, 1.3])
    y = torch.tensor([1.0, 1.0, 0.0, 0.0])
    # positives: max(0, 0.5 - 1) = 0, max(0, 1.5 - 1) = 0.5; negatives: max(0, 1.2 - 1) = 0.2, max(0, 1.2 - 1.3) = 0
    assert contrastive_loss(d, y, 1.0, 1.2).item() == pytest.approx((0 + 0.5 + 0.2 + 0) / 4)


def adjacency_case():
    q = torch.tensor([[1.0, 0.0, 0.5], [0.0, 2.0, 0.0]], requires_grad=True)  # 2 subgoals + "land"
    psi_state = torch.tensor([[0.0, 0.0], [1.0, 0.0]], requires_grad=True)
    psi_subgoals = torch.tensor([[3.0, 0.0], [0.0, 4.0]], requires_grad=True)
    # distances: state 0 -> [3, 4], state 1 -> [2, sqrt(17)]; hinge at epsilon 1.1, land has no penalty
    penalty = np.array([[1.9, 2.9, 0.0], [0.9, math.sqrt(17) - 1.1, 0.0]])
    return q, psi_state, psi_subgoals, penalty


def softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def test_adjacency_loss_matches_formula_and_gradient_reaches_only_q():
    q, psi_state, psi_subgoals, penalty = adjacency_case()
    tau = 0.5
    loss = adjacency_loss(q, tau, psi_state, psi_subgoals, epsilon=1.1)
    pi = softmax(q.detach().numpy() / tau)
    per_state = (pi * penalty).sum(axis=1)
    assert loss.item() == pytest.approx(per_state.mean(), rel=1e-6)
    loss.backward()
    # d/dQ of mean_b sum_a pi_a pen_a is pi_a (pen_a - L_b) / (tau B)
    expected_grad = pi * (penalty - per_state[:, None]) / (tau * 2)
    np.testing.assert_allclose(q.grad.numpy(), expected_grad, rtol=1e-5, atol=1e-7)
    assert psi_state.grad is None and psi_subgoals.grad is None


def test_adjacency_loss_valid_mask_removes_actions_from_the_policy():
    q, psi_state, psi_subgoals, penalty = adjacency_case()
    mask = np.array([False, True, True])
    loss = adjacency_loss(q, 1.0, psi_state, psi_subgoals, 1.1, valid_mask=mask)
    pi = softmax(np.where(mask, q.detach().numpy(), -np.inf))
    assert loss.item() == pytest.approx((pi * penalty).sum(axis=1).mean(), rel=1e-6)
    with pytest.raises(ValueError, match="no valid action"):
        adjacency_loss(q, 1.0, psi_state, psi_subgoals, 1.1, valid_mask=np.array([[True] * 3, [False] * 3]))


def test_adjacency_loss_accepts_per_state_subgoals():
    q, psi_state, psi_subgoals, _ = adjacency_case()
    shared = adjacency_loss(q, 0.5, psi_state, psi_subgoals, 1.1)
    per_state = adjacency_loss(q, 0.5, psi_state, psi_subgoals.expand(2, 2, 2), 1.1)
    assert per_state.item() == pytest.approx(shared.item())


def test_adjacency_mask_keeps_adjacent_subgoals_and_always_one():
    psi_state = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    near = torch.tensor([[5.0, 0.0], [3.0, 0.0], [0.5, 0.0]])
    assert adjacency_mask(psi_state, near, 1.1).tolist() == [[False, False, True]] * 2
    far = torch.tensor([[5.0, 0.0], [3.0, 0.0]])
    mask = adjacency_mask(psi_state, far, 1.1)
    assert mask.tolist() == [[False, True]] * 2 and bool(mask.any(dim=1).all())


# --- network and memory ---------------------------------------------------------------------------------------

def test_network_embeds_normalised_cell_coordinates():
    np.testing.assert_allclose(normalised_coordinates([0, 8, 80, 4 * 9 + 2], (9, 9)),
                               [[0, 0], [0, 1], [1, 1], [0.5, 0.25]])
    net = AdjacencyNetwork(embedding_dim=32, seed=3)
    emb = net.embed_cells(np.array([0, 5, 80]), (9, 9))
    assert emb.shape == (3, 32) and emb.requires_grad
    again = AdjacencyNetwork(embedding_dim=32, seed=3).embed_cells(np.array([0, 5, 80]), (9, 9))
    torch.testing.assert_close(emb, again)


def test_memory_matches_reference_on_small_trajectories():
    memory = AdjacencyMemory((3, 4), k_steps=2)
    trajectories = [[0, 1, 2, 3], [4, 5, 5, 6, 10], [11]]
    memory.add_trajectories([np.array(t) for t in trajectories])
    np.testing.assert_array_equal(memory.adjacency, reference_adjacency(trajectories, 12, 2))
    assert memory.adjacency[0, 2] and not memory.adjacency[0, 3]
    assert memory.adjacency[5, 10] and not memory.adjacency[4, 10]
    assert not memory.adjacency.diagonal().any()
    assert set(np.flatnonzero(memory.visited)) == {0, 1, 2, 3, 4, 5, 6, 10, 11}


def test_memory_ignores_trailing_padding_in_a_batch():
    padded = AdjacencyMemory((3, 4), k_steps=3)
    padded.add_trajectories(np.array([[0, 1, 2, -1, -1], [7, 6, 5, 4, 8]]))
    ragged = AdjacencyMemory((3, 4), k_steps=3)
    ragged.add_trajectories([np.array([0, 1, 2]), np.array([7, 6, 5, 4, 8])])
    np.testing.assert_array_equal(padded.adjacency, ragged.adjacency)
    np.testing.assert_array_equal(padded.visited, ragged.visited)
    with pytest.raises(ValueError, match="outside"):
        padded.add_trajectories(np.array([[0, 12]]))


def test_memory_is_sized_for_every_cell_of_a_64x64_map():
    gmap = parse_map_text("L" + "." * 63 + "\n" + ("." * 64 + "\n") * 63, validate=False)
    memory = AdjacencyMemory(gmap.shape, k_steps=10)
    assert memory.num_cells == 4096 and memory.adjacency.shape == (4096, 4096)
    walks = random_walks(gmap, 64, 300, seed=1)
    memory.add_trajectories(walks)
    adjacency = memory.adjacency
    assert (adjacency == adjacency.T).all() and not adjacency.diagonal().any()
    expected = reference_adjacency(walks[:2].tolist(), 4096, 10)
    assert adjacency[expected].all()
    assert memory.num_visited > 1500  # more distinct states than HRAC's fixed matrix holds
    i, j, y = memory.sample_pairs(4096, np.random.default_rng(0))
    assert y.sum() == 2048
    assert adjacency[i[y == 1], j[y == 1]].all()
    assert not adjacency[i[y == 0], j[y == 0]].any()
    assert memory.visited[i].all() and memory.visited[j].all() and (i != j).all()


def test_sample_pairs_falls_back_to_one_class_and_rejects_an_empty_memory():
    memory = AdjacencyMemory((2, 2), k_steps=3)
    with pytest.raises(ValueError, match="no pairs"):
        memory.sample_pairs(8, np.random.default_rng(0))
    memory.add_trajectories(np.array([0, 1, 3]))  # every visited pair is adjacent: no negatives exist
    i, j, y = memory.sample_pairs(8, np.random.default_rng(0))
    assert y.tolist() == [1.0] * 8
    memory.add_trajectories(np.array([2]))  # 2 is visited but adjacent to nothing
    _, _, y = memory.sample_pairs(8, np.random.default_rng(0))
    assert y.sum() == 4


# --- training schedule, learning and evaluation ---------------------------------------------------------------

def test_trainer_follows_the_pretrain_then_retrain_schedule(wall_map: GridMap):
    config = AdjacencyConfig(k_steps=2, pairs_per_epoch=128, pretrain_after_steps=100, pretrain_epochs=2,
                             retrain_every_steps=50, retrain_epochs=1)
    trainer = AdjacencyTrainer(wall_map.shape, config)
    trainer.observe(random_walks(wall_map, 4, 20, seed=2), env_steps=80)
    assert trainer.maybe_train(80) is None
    first = trainer.maybe_train(100)
    assert first is not None and first["epochs"] == 2
    assert trainer.maybe_train(140) is None
    second = trainer.maybe_train(150)
    assert second is not None and second["epochs"] == 1 and trainer.epochs_trained == 3


def test_training_is_deterministic_under_a_seed(wall_map: GridMap):
    def train() -> list[torch.Tensor]:
        trainer = AdjacencyTrainer(wall_map.shape, AdjacencyConfig(k_steps=2, pairs_per_epoch=256, seed=5))
        trainer.observe(random_walks(wall_map, 8, 20, seed=3), env_steps=0)
        trainer.train_epochs(2)
        return [p.detach().clone() for p in trainer.network.parameters()]

    for a, b in zip(train(), train(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_psi_separates_cells_across_a_wall_and_joins_corridor_neighbours(trained_wall: AdjacencyTrainer):
    def dist(a: int, b: int) -> float:
        emb = trained_wall.embed_cells([a, b])
        return float(torch.linalg.vector_norm(emb[0] - emb[1]))

    across = [dist(cell(r, 3), cell(r, 5)) for r in range(6)]  # 2 cells apart, >= 6 steps around the wall
    corridor = [dist(cell(r, 1), cell(r, 2)) for r in range(6)] + [dist(cell(r, 6), cell(r + 1, 6)) for r in range(6)]
    assert min(across) > 2 * max(corridor)
    assert np.mean(across) > trained_wall.config.delta_pos
    assert max(corridor) < trained_wall.epsilon


def test_adjacency_accuracy_is_above_chance_after_training(wall_map: GridMap, trained_wall: AdjacencyTrainer):
    trained = adjacency_accuracy(trained_wall.network, wall_map, DOOR_K, rng=1)
    assert trained > 0.85
    untrained = adjacency_accuracy(AdjacencyNetwork(), wall_map, DOOR_K, rng=1)
    assert untrained == pytest.approx(0.5, abs=0.1)  # an untrained psi calls (almost) everything adjacent
