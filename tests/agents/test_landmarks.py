"""HRGL's landmarks: FPS, RND and its queue, the dynamic goal, planning, pseudo-landmarks and the loss."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hrgl_bench.agents.hierarchy.landmarks import (
    RandomNetworkDistillation,
    RNDConfig,
    TargetLandmarkQueue,
    component_centroids,
    connected_components,
    coverage_landmarks,
    cut_long_edges,
    dijkstra,
    dynamic_goal,
    farthest_point_sampling,
    landmark_loss,
    plan_first_landmark,
    pseudo_landmark,
)


@pytest.fixture(autouse=True)
def single_thread_torch():
    # The RND MLPs are small; one thread avoids contention overhead on shared cores.
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


# --- coverage landmarks ---------------------------------------------------------------------------------------

SQUARE = np.array([[1.0, 1.0], [0.0, 0.0], [2.0, 1.5], [4.0, 4.0], [1.5, 3.0], [0.0, 4.0], [4.0, 0.0], [2.0, 2.0]])


def test_fps_picks_the_corners_of_a_square_before_interior_points():
    picks = farthest_point_sampling(SQUARE, 4, start=1)  # start at corner (0, 0)
    assert picks.tolist()[:2] == [1, 3]  # then the opposite corner
    assert set(picks.tolist()) == {1, 3, 5, 6}
    assert farthest_point_sampling(SQUARE, 5, start=1)[-1] == 7  # the centre is next-farthest


def test_fps_handles_random_start_duplicates_and_small_sets():
    picks = farthest_point_sampling(SQUARE, 3, start=np.random.default_rng(0))
    assert picks.size == 3 and np.unique(picks).size == 3
    duplicated = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    assert farthest_point_sampling(duplicated, 5).tolist() == [0, 2]
    assert farthest_point_sampling(np.zeros((0, 2)), 3).size == 0


def test_coverage_landmarks_in_xy_and_psi_space():
    visited = np.array([0, 0, 1, 9, 10, 99, 90])  # flat cells of a 10 x 10 map, with a repeat
    xy = coverage_landmarks(visited, None, 3, space="xy", shape=(10, 10))
    # (0,0), then (9,9), then (0,9) and (9,0) tie at distance 9 and the lower index (cell 9) wins
    assert xy.tolist() == [0, 99, 9]
    psi = coverage_landmarks(visited, lambda cells: np.stack([cells % 10, cells // 10], 1).astype(float), 3)
    assert psi.tolist() == xy.tolist()  # an embedding that is just (col, row) gives the same landmarks
    with pytest.raises(ValueError, match="shape"):
        coverage_landmarks(visited, None, 3, space="xy")


# --- RND and the target landmark queue -----------------------------------------------------------------------

def test_rnd_novelty_drops_on_the_cells_it_was_trained_on():
    rnd = RandomNetworkDistillation((16, 16), RNDConfig(seed=0))
    seen = np.arange(0, 40)
    before = rnd.novelty(seen)
    assert before.shape == (40,) and (before > 0).all()
    for _ in range(150):
        rnd.update(seen)
    assert rnd.novelty(seen).mean() < 0.2 * before.mean()
    twin = RandomNetworkDistillation((16, 16), RNDConfig(seed=0))
    np.testing.assert_array_equal(twin.novelty(seen), before)


def test_rnd_extra_features_are_checked():
    rnd = RandomNetworkDistillation((4, 4), RNDConfig(extra_features=1))
    assert rnd.novelty([0, 1], extra=np.array([[0.5], [1.0]])).shape == (2,)
    with pytest.raises(ValueError, match="extra"):
        rnd.novelty([0, 1])


def test_queue_order_size_eviction_and_duplicates():
    queue = TargetLandmarkQueue(3)
    queue.offer([10, 11, 12], [0.5, 0.1, 0.9])
    assert queue.cells.tolist() == [12, 10, 11] and len(queue) == 3
    queue.offer([13], [0.05])  # full and worse than the worst: rejected
    assert queue.cells.tolist() == [12, 10, 11]
    queue.offer([14], [0.3])  # beats the worst (11): 11 is evicted
    assert queue.cells.tolist() == [12, 10, 14]
    queue.offer([10], [0.95])  # a queued cell offered again keeps its better score
    assert queue.cells.tolist() == [10, 12, 14]
    queue.offer([12], [0.2])  # a worse re-offer changes nothing
    np.testing.assert_allclose(queue.scores, [0.95, 0.9, 0.3])
    queue.offer([5], [0.3])  # ties with the worst (14, 0.3): the lower cell index ranks first
    assert queue.cells.tolist() == [10, 12, 5]
    queue.offer([7, 7], [0.1, 0.99])  # duplicates within one offer count once, at their best
    assert queue.cells.tolist() == [7, 10, 12] and queue.scores[0] == 0.99
    assert queue.top(2).tolist() == [7, 10] and queue.top(10).tolist() == [7, 10, 12]


def test_queue_filters_without_forgetting_and_rescores():
    queue = TargetLandmarkQueue(4)
    queue.offer([3, 8, 1, 6], [0.4, 0.3, 0.2, 0.1])
    uncovered = np.ones(9, dtype=bool)
    uncovered[[8, 6]] = False
    # One env's episode sees only its still-uncovered entries; the run-wide queue keeps them all.
    assert queue.top_where(uncovered, 4).tolist() == [3, 1]
    assert queue.top_where(uncovered, 1).tolist() == [3]
    assert queue.cells.tolist() == [3, 8, 1, 6]
    # New novelty (in cells order) re-ranks: 3 has been visited since, 6 has not.
    queue.rescore([0.05, 0.3, 0.2, 0.5])
    assert queue.cells.tolist() == [6, 8, 1, 3]
    np.testing.assert_allclose(queue.scores, [0.5, 0.3, 0.2, 0.05])
    with pytest.raises(ValueError, match="outside the 5-cell mask"):
        queue.top_where(np.ones(5, dtype=bool), 2)
    with pytest.raises(ValueError, match="4 finite scores"):
        queue.rescore([0.1, 0.2])
    with pytest.raises(ValueError, match="finite"):
        queue.offer([4], [float("nan")])
    restored = TargetLandmarkQueue(4)
    restored.load_state_dict(queue.state_dict())
    assert restored.cells.tolist() == queue.cells.tolist()


# --- dynamic goal ---------------------------------------------------------------------------------------------

GOALS = np.array([
    [0.9, 0.8, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.3, 0.2],
    [0.0, 0.0, 0.0, 0.0, 0.5, 0.1],
    [0.0, 0.0, 0.0, 0.0, 0.4, 0.0],
    [0.0, 0.0, 0.05, 0.0, 0.0, 0.0],
])


def test_component_centroids_and_sizes():
    labels, count = connected_components(GOALS > 0)
    assert count == 3
    centroids, sizes = component_centroids(labels, count)
    assert sizes.tolist() == [2, 5, 1]
    np.testing.assert_allclose(centroids, [[0, 0.5], [(1 + 1 + 2 + 2 + 3) / 5, (4 + 5 + 4 + 5 + 4) / 5], [4, 2]])


def test_dynamic_goal_largest_versus_nearest():
    assert dynamic_goal(GOALS) == pytest.approx((1.8, 4.4))
    assert dynamic_goal(GOALS, strategy="nearest", position=(0, 0)) == pytest.approx((0.0, 0.5))
    assert dynamic_goal(GOALS, strategy="nearest", position=(4, 1)) == pytest.approx((4.0, 2.0))
    assert dynamic_goal(GOALS, threshold=0.35) == pytest.approx((0.0, 0.5))  # the 0.9/0.8 pair now wins
    assert dynamic_goal(np.zeros((3, 3))) is None
    with pytest.raises(ValueError, match="position"):
        dynamic_goal(GOALS, strategy="nearest")


def test_dynamic_goal_can_snap_a_centroid_into_its_component():
    ring = np.ones((3, 3))
    ring[1, 1] = 0.0
    assert dynamic_goal(ring) == pytest.approx((1.0, 1.0))  # the centre is the covered hole
    snapped = dynamic_goal(ring, snap_to_component=True)
    assert snapped == pytest.approx((0.0, 1.0))  # the nearest ring block, first in raster order


# --- planning -------------------------------------------------------------------------------------------------

def test_dijkstra_on_a_known_weighted_graph():
    inf = math.inf
    weights = np.full((5, 5), inf)
    for a, b, w in [(0, 1, 4), (0, 2, 1), (2, 1, 2), (1, 3, 1), (2, 3, 5), (3, 4, 3)]:
        weights[a, b] = weights[b, a] = w
    assert dijkstra(weights, 0, 4) == [0, 2, 1, 3, 4]  # 1 + 2 + 1 + 3 = 7 beats 8 and 9
    weights[3, 4] = weights[4, 3] = inf
    assert dijkstra(weights, 0, 4) is None


def test_cut_keeps_short_edges_and_each_nodes_best_edge():
    d = np.array([
        [0.0, 1.0, 5.0, 9.0],
        [1.0, 0.0, 4.0, 8.0],
        [5.0, 4.0, 0.0, 6.0],
        [9.0, 8.0, 6.0, 0.0],
    ])
    kept = np.isfinite(cut_long_edges(d, cut_threshold=2.0))
    # 0-1 is short; 2's best edge is 2-1 (4.0) and 3's best is 3-2 (6.0); the rest are cut
    expected = {(0, 1), (1, 2), (2, 3)}
    assert {(a, b) for a, b in zip(*np.nonzero(np.triu(kept)), strict=True)} == expected
    assert (kept == kept.T).all() and not kept.diagonal().any()


def test_plan_follows_short_hops_and_falls_back_to_the_direct_edge():
    line = np.array([[0.0], [3.0], [1.0], [2.0]])  # start 0, goal 1, landmarks at 1.0 and 2.0
    assert plan_first_landmark(line, 0, 1, cut_threshold=1.5) == [0, 2, 3, 1]
    assert plan_first_landmark(torch.tensor(line), 0, 1, cut_threshold=5.0) == [0, 1]
    clusters = np.array([[0.0], [0.5], [10.0], [10.5]])  # only the long link joins the two clusters
    assert plan_first_landmark(clusters, 0, 3, cut_threshold=1.0) == [0, 3]
    assert plan_first_landmark(clusters, 2, 2, cut_threshold=1.0) == [2]


def test_pseudo_landmark_steps_delta_towards_the_landmark_without_overshoot():
    step = pseudo_landmark([0.0, 0.0], [3.0, 4.0], delta=2.0)
    np.testing.assert_allclose(step, [1.2, 1.6])
    assert np.linalg.norm(step) == pytest.approx(2.0)
    np.testing.assert_allclose(pseudo_landmark([1.0, 1.0], [2.0, 1.0], delta=2.0), [2.0, 1.0])
    np.testing.assert_allclose(pseudo_landmark([1.0, 1.0], [1.0, 1.0], delta=2.0), [1.0, 1.0])
    batch = pseudo_landmark([[0.0, 0.0], [5.0, 5.0]], [[0.0, 10.0], [5.0, 6.0]], delta=2.0)
    np.testing.assert_allclose(batch, [[0.0, 2.0], [5.0, 6.0]])


# --- landmark loss --------------------------------------------------------------------------------------------

def test_landmark_loss_matches_the_formula_in_psi_and_cell_space():
    q = torch.tensor([[0.0, 1.0, 2.0]], requires_grad=True)  # two subgoals and "land"
    tau = 1.0
    pi = np.exp([0.0, 1.0, 2.0]) / np.exp([0.0, 1.0, 2.0]).sum()
    psi_pseudo = torch.tensor([[0.0, 0.0]])
    psi_subgoals = torch.tensor([[0.0, 2.0], [1.0, 0.0]])
    loss = landmark_loss(q, tau, psi_pseudo, psi_subgoals, epsilon=0.5)
    assert loss.item() == pytest.approx(pi[0] * 1.5 + pi[1] * 0.5, rel=1e-6)
    loss.backward()
    assert q.grad is not None and q.grad.abs().sum() > 0
    cell_loss = landmark_loss(q, tau, None, None, epsilon=1.0, space="cell",
                              pseudo_cells=np.array([[1.0, 1.0]]), subgoal_cells=np.array([[1.0, 4.0], [2.0, 1.0]]))
    assert cell_loss.item() == pytest.approx(pi[0] * (9.0 - 1.0) + pi[1] * 0.0, rel=1e-6)
    with pytest.raises(ValueError, match="pseudo_cells"):
        landmark_loss(q, tau, None, None, 1.0, space="cell")
