"""HRGL's landmark machinery (paper section 4): landmark sampling, the dynamic goal, planning and the loss.

* **Coverage landmarks:** greedy farthest point sampling over the cells visited so far, in psi-space
  (the paper) or in cell coordinates (HIGL's choice); the caller decides.
* **Target landmarks:** one fixed-size priority queue for the run of the target cells the UAV visited, ranked by
  Random Network Distillation novelty ``0.5 ||f(x) - f_hat(x)||^2``; each episode plans over the entries whose
  block it has not yet covered.
* **Dynamic goal:** the pooled global target map is binarised, split into 4-connected components
  (:func:`~hrgl_bench.maps.graph.connected_components`), and the centroid of the largest (the paper's
  choice) or of the nearest component is the goal.
* **Planning:** a complete graph over the current state, the landmarks and the goal, weighted by
  psi-distance, loses its long edges (each node keeps its shortest), and Dijkstra finds the path whose
  first landmark the high-level policy is steered towards through a pseudo-landmark a short step away.
* **Landmark loss:** ``E_s sum_g pi(g|s) max(0, dist(pseudo, g) - epsilon)`` under the Boltzmann policy
  ``pi = softmax(Q / tau)``, the same DDQN formulation as ACHMP's adjacency loss, with the gradient
  reaching Q only; ``dist`` is psi-distance or, as an option, squared distance in cell coordinates.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch import nn

from hrgl_bench.agents.hierarchy.adjacency import (
    Shape,
    cell_positions,
    normalised_coordinates,
    pairwise_distances,
    policy_weighted_hinge,
    seeded_mlp,
)
from hrgl_bench.maps.graph import connected_components

Space = Literal["psi", "xy"]
LossSpace = Literal["psi", "cell"]
GoalStrategy = Literal["largest", "nearest"]
EmbedFn = Callable[[np.ndarray], np.ndarray | torch.Tensor]


def _to_numpy(values: np.ndarray | torch.Tensor | Sequence) -> np.ndarray:
    if isinstance(values, torch.Tensor):
        return values.detach().cpu().numpy()
    return np.asarray(values)


# --- coverage landmarks -------------------------------------------------------------------------------------

def farthest_point_sampling(points: np.ndarray | torch.Tensor, k: int,
                            start: int | np.random.Generator = 0) -> np.ndarray:
    """Indices of up to ``k`` points chosen greedily, each the farthest from those already chosen.

    ``start`` is the first index, or a generator that draws it. Selection stops early once every
    remaining point coincides with a chosen one, so the indices always name distinct points. Ties go
    to the lowest index.
    """
    pts = _to_numpy(points).astype(np.float64)
    if pts.ndim != 2:
        raise ValueError(f"points must be (M, D), got shape {pts.shape}")
    m = pts.shape[0]
    if m == 0 or k <= 0:
        return np.zeros(0, dtype=np.int64)
    first = int(start.integers(m)) if isinstance(start, np.random.Generator) else int(start)
    if not 0 <= first < m:
        raise ValueError(f"start index {first} is outside the {m} points")
    chosen = [first]
    nearest = np.linalg.norm(pts - pts[first], axis=1)
    while len(chosen) < min(k, m):
        candidate = int(np.argmax(nearest))
        if nearest[candidate] <= 0.0:
            break
        chosen.append(candidate)
        nearest = np.minimum(nearest, np.linalg.norm(pts - pts[candidate], axis=1))
    return np.asarray(chosen, dtype=np.int64)


def coverage_landmarks(visited_cells: np.ndarray | Sequence[int], embed_fn: EmbedFn | None, k: int,
                       space: Space = "psi", *, shape: Shape | None = None,
                       start: int | np.random.Generator = 0) -> np.ndarray:
    """Up to ``k`` flat cells spread over the visited ones by FPS, best-spread first.

    ``space="psi"`` measures distance between ``embed_fn(cells)`` embeddings; ``space="xy"`` between
    ``(row, col)`` coordinates and needs ``shape``. Duplicate visits are merged first; ``start`` indexes
    the sorted distinct cells.
    """
    cells = np.unique(np.asarray(visited_cells, dtype=np.int64).reshape(-1))
    if space == "psi":
        if embed_fn is None:
            raise ValueError("space='psi' needs embed_fn")
        points = _to_numpy(embed_fn(cells)) if cells.size else np.zeros((0, 1))
    elif space == "xy":
        if shape is None:
            raise ValueError("space='xy' needs the map shape")
        points = cell_positions(cells, shape)
    else:
        raise ValueError(f"space must be 'psi' or 'xy', got {space!r}")
    return cells[farthest_point_sampling(points, k, start)]


# --- target landmarks: RND novelty and the priority queue ---------------------------------------------------

@dataclass(frozen=True)
class RNDConfig:
    """Random network distillation over normalised cell coordinates (HIGL: 300 hidden, 128 out)."""

    hidden: tuple[int, ...] = (300, 300)  # hidden widths of both the target and the predictor MLP
    output_dim: int = 128  # size of the random features the predictor regresses
    extra_features: int = 0  # optional features appended to the two coordinates (battery, time, ...)
    lr: float = 1e-3  # Adam learning rate of the predictor
    seed: int = 0  # the target uses this seed, the predictor seed + 1

    def __post_init__(self) -> None:
        if self.output_dim <= 0 or self.lr <= 0 or self.extra_features < 0:
            raise ValueError(f"invalid RND config {self}")
        if any(width <= 0 for width in self.hidden):
            raise ValueError(f"hidden widths must be positive, got {self.hidden}")


class RandomNetworkDistillation(nn.Module):
    """Novelty of grid cells: how badly a trained predictor matches a fixed random network there."""

    def __init__(self, shape: Shape, config: RNDConfig | None = None):
        super().__init__()
        self.config = config or RNDConfig()
        self.shape = (int(shape[0]), int(shape[1]))
        in_dim = 2 + self.config.extra_features
        self.target = seeded_mlp(in_dim, self.config.hidden, self.config.output_dim, self.config.seed)
        self.predictor = seeded_mlp(in_dim, self.config.hidden, self.config.output_dim, self.config.seed + 1)
        self.target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.predictor.parameters(), lr=self.config.lr)

    def _inputs(self, cells: np.ndarray | Sequence[int], extra: np.ndarray | None) -> torch.Tensor:
        unit = normalised_coordinates(cells, self.shape)
        width = self.config.extra_features
        if width:
            if extra is None:
                raise ValueError(f"this RND expects {width} extra features per cell")
            extra = np.asarray(extra, dtype=np.float32).reshape(unit.shape[0], width)
            unit = np.concatenate([unit, extra], axis=1)
        elif extra is not None:
            raise ValueError("this RND was configured without extra features")
        return torch.from_numpy(unit)

    def _novelty(self, inputs: torch.Tensor) -> torch.Tensor:
        return 0.5 * (self.predictor(inputs) - self.target(inputs)).pow(2).sum(dim=1)

    def novelty(self, cells: np.ndarray | Sequence[int], extra: np.ndarray | None = None) -> np.ndarray:
        """``(M,)`` float64 novelty ``0.5 ||f - f_hat||^2`` of flat cells."""
        with torch.no_grad():
            return self._novelty(self._inputs(cells, extra)).double().numpy()

    def update(self, cells: np.ndarray | Sequence[int], extra: np.ndarray | None = None) -> float:
        """One Adam step of the predictor towards the target on these cells; returns the mean novelty."""
        loss = self._novelty(self._inputs(cells, extra)).mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return float(loss.detach())


class TargetLandmarkQueue:
    """Fixed-size priority queue of target cells keyed by novelty.

    Rules, exactly: a cell appears at most once, with the best score it was offered. Entries are
    ordered by score, highest first, ties by lower cell index. After :meth:`offer` the queue holds the
    ``capacity`` first entries, in that order, of its previous entries together with the offered ones;
    so an offer enters while the queue has room or when it beats the last (worst) entry, which is
    evicted. That is the paper's rule, with ties settled deterministically instead of by arrival.
    """

    def __init__(self, capacity: int):
        if capacity <= 0:
            raise ValueError(f"capacity must be positive, got {capacity}")
        self.capacity = int(capacity)
        self._cells = np.zeros(0, dtype=np.int64)
        self._scores = np.zeros(0, dtype=np.float64)

    def __len__(self) -> int:
        return int(self._cells.size)

    @property
    def cells(self) -> np.ndarray:
        """Queued cells, best first."""
        return self._cells.copy()

    @property
    def scores(self) -> np.ndarray:
        """Their scores, in the same order."""
        return self._scores.copy()

    def offer(self, cells: np.ndarray | Sequence[int], novelty: np.ndarray | Sequence[float]) -> None:
        """Offer cells with their novelty; the caller offers only cells of still-uncovered targets."""
        new_cells = np.asarray(cells, dtype=np.int64).reshape(-1)
        new_scores = np.asarray(novelty, dtype=np.float64).reshape(-1)
        if new_cells.shape != new_scores.shape:
            raise ValueError(f"{new_cells.size} cells but {new_scores.size} novelty scores")
        if not np.isfinite(new_scores).all():
            raise ValueError("novelty scores must be finite")
        all_cells = np.concatenate([self._cells, new_cells])
        all_scores = np.concatenate([self._scores, new_scores])
        # Best score per cell: sort by cell, then score descending, and keep each cell's first row.
        by_cell = np.lexsort((-all_scores, all_cells))
        all_cells, all_scores = all_cells[by_cell], all_scores[by_cell]
        first = np.ones(all_cells.size, dtype=bool)
        first[1:] = all_cells[1:] != all_cells[:-1]
        all_cells, all_scores = all_cells[first], all_scores[first]
        ranked = np.lexsort((all_cells, -all_scores))[:self.capacity]
        self._cells, self._scores = all_cells[ranked], all_scores[ranked]

    def top(self, k: int) -> np.ndarray:
        """The best ``min(k, len)`` cells, best first."""
        return self._cells[:max(int(k), 0)].copy()

    def top_where(self, allowed_flat_mask: np.ndarray, k: int) -> np.ndarray:
        """The best ``k`` queued cells that ``allowed_flat_mask`` (one bool per flat cell) allows, best first;
        the queue itself is left as it is (one run-wide queue serves every env's episode)."""
        allowed = np.asarray(allowed_flat_mask, dtype=bool).reshape(-1)
        if self._cells.size and self._cells.max() >= allowed.size:
            raise ValueError(f"queued cell {self._cells.max()} is outside the {allowed.size}-cell mask")
        return self._cells[allowed[self._cells]][:max(int(k), 0)].copy()

    def rescore(self, novelty: np.ndarray | Sequence[float]) -> None:
        """Replace the queued cells' scores (in :attr:`cells` order) and re-rank them: the novelty of a cell
        falls as the RND predictor trains on it, and a stale score would keep a visited cell on top."""
        scores = np.asarray(novelty, dtype=np.float64).reshape(-1)
        if scores.shape != self._scores.shape or not np.isfinite(scores).all():
            raise ValueError(f"rescore needs {self._scores.size} finite scores, got {scores.size}")
        order = np.lexsort((self._cells, -scores))
        self._cells, self._scores = self._cells[order], scores[order]

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"cells": self._cells.copy(), "scores": self._scores.copy()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self._cells = np.asarray(state["cells"], dtype=np.int64).copy()
        self._scores = np.asarray(state["scores"], dtype=np.float64).copy()


# --- the dynamic goal ---------------------------------------------------------------------------------------

def component_centroids(labels: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """``(count, 2)`` float ``(row, col)`` centroids of labels 1..count and their ``(count,)`` sizes."""
    flat = np.asarray(labels).reshape(-1)
    rows, cols = np.indices(np.asarray(labels).shape)
    sizes = np.bincount(flat, minlength=count + 1)[1:count + 1]
    sum_r = np.bincount(flat, weights=rows.reshape(-1), minlength=count + 1)[1:count + 1]
    sum_c = np.bincount(flat, weights=cols.reshape(-1), minlength=count + 1)[1:count + 1]
    safe = np.maximum(sizes, 1)
    return np.stack([sum_r / safe, sum_c / safe], axis=-1), sizes


def _snap_to_component(labels: np.ndarray, label: int, point: np.ndarray) -> np.ndarray:
    members = np.argwhere(labels == label).astype(np.float64)
    return members[int(np.argmin(np.linalg.norm(members - point, axis=1)))]


def dynamic_goal(global_target_map: np.ndarray, threshold: float = 0.0, strategy: GoalStrategy = "largest",
                 position: Sequence[float] | None = None, *,
                 snap_to_component: bool = False) -> tuple[float, float] | None:
    """The dynamic final goal ``(row, col)`` in global-grid coordinates, or None when nothing is left.

    Blocks of the pooled target map above ``threshold`` are uncovered; among their 4-connected
    components the goal is the centroid of the largest (ties: lowest label) or, with ``"nearest"``,
    the one nearest ``position`` (ties: lowest label). A centroid can fall outside a non-convex
    component; ``snap_to_component`` moves it to the component's block nearest to it.
    """
    labels, count = connected_components(np.asarray(global_target_map) > threshold)
    if count == 0:
        return None
    centroids, sizes = component_centroids(labels, count)
    if strategy == "largest":
        pick = int(np.argmax(sizes))
    elif strategy == "nearest":
        if position is None:
            raise ValueError("strategy='nearest' needs the agent's position")
        pick = int(np.argmin(np.linalg.norm(centroids - np.asarray(position, dtype=np.float64), axis=1)))
    else:
        raise ValueError(f"strategy must be 'largest' or 'nearest', got {strategy!r}")
    goal = centroids[pick]
    if snap_to_component:
        goal = _snap_to_component(labels, pick + 1, goal)
    return float(goal[0]), float(goal[1])


# --- planning -----------------------------------------------------------------------------------------------

def psi_distance_matrix(nodes_embed: np.ndarray | torch.Tensor) -> np.ndarray:
    """``(K, K)`` Euclidean distances between node embeddings ``(K, E)``."""
    nodes = _to_numpy(nodes_embed).astype(np.float64)
    if nodes.ndim != 2:
        raise ValueError(f"node embeddings must be (K, E), got shape {nodes.shape}")
    return np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=-1)


def cut_long_edges(distances: np.ndarray, cut_threshold: float) -> np.ndarray:
    """Edge weights with edges longer than ``cut_threshold`` set to inf, except that every node keeps
    its shortest edge (ties: lower index), so no node is left isolated. The diagonal is inf."""
    dist = np.asarray(distances, dtype=np.float64)
    k = dist.shape[0]
    off_diagonal = dist.copy()
    np.fill_diagonal(off_diagonal, np.inf)
    keep = off_diagonal <= cut_threshold
    if k > 1:
        best = np.argmin(off_diagonal, axis=1)
        keep[np.arange(k), best] = True
        keep[best, np.arange(k)] = True
    np.fill_diagonal(keep, False)
    return np.where(keep, dist, np.inf)


def dijkstra(weights: np.ndarray, source: int, target: int) -> list[int] | None:
    """Shortest path ``[source, ..., target]`` on a dense graph whose absent edges weigh inf; None when
    the target is unreachable. Equal distances are settled by lower node index."""
    w = np.asarray(weights, dtype=np.float64)
    k = w.shape[0]
    dist = np.full(k, np.inf)
    parent = np.full(k, -1, dtype=np.int64)
    done = np.zeros(k, dtype=bool)
    dist[source] = 0.0
    heap = [(0.0, source)]
    while heap:
        d, node = heapq.heappop(heap)
        if done[node]:
            continue
        done[node] = True
        if node == target:
            break
        for nxt in np.flatnonzero(np.isfinite(w[node]) & ~done):
            candidate = d + w[node, nxt]
            if candidate < dist[nxt]:
                dist[nxt], parent[nxt] = candidate, node
                heapq.heappush(heap, (candidate, int(nxt)))
    if not done[target]:
        return None
    path = [target]
    while path[-1] != source:
        path.append(int(parent[path[-1]]))
    return path[::-1]


def plan_first_landmark(nodes_embed: np.ndarray | torch.Tensor, start_index: int, goal_index: int,
                        cut_threshold: float) -> list[int]:
    """Shortest psi-distance path of node indices from the current state to the dynamic goal.

    Nodes are the current state, the landmarks and the goal, in any order the caller names by index;
    ``path[1]`` is the first landmark to head for (the goal itself when the path is direct). Edges
    longer than ``cut_threshold`` are cut, each node keeping its shortest. If the cut graph leaves the
    goal unreachable (two clusters whose only links were cut), the direct edge is used and the path is
    ``[start, goal]``: the goal is then the best available long-range hint.
    """
    dist = psi_distance_matrix(nodes_embed)
    k = dist.shape[0]
    if not (0 <= start_index < k and 0 <= goal_index < k):
        raise ValueError(f"start {start_index} and goal {goal_index} must index the {k} nodes")
    if start_index == goal_index:
        return [int(start_index)]
    path = dijkstra(cut_long_edges(dist, cut_threshold), int(start_index), int(goal_index))
    return path if path is not None else [int(start_index), int(goal_index)]


def pseudo_landmark(current_xy: np.ndarray | Sequence[float], landmark_xy: np.ndarray | Sequence[float],
                    delta: float) -> np.ndarray:
    """``current + delta (landmark - current) / ||landmark - current||`` in cell coordinates, per row.

    A landmark closer than ``delta`` is returned itself rather than overshot, since a point past it
    would steer the subgoal beyond where the plan goes; that also covers landmark == current.
    Works on ``(2,)`` or ``(B, 2)`` inputs.
    """
    current = np.asarray(current_xy, dtype=np.float64)
    landmark = np.asarray(landmark_xy, dtype=np.float64)
    if delta < 0:
        raise ValueError(f"delta must not be negative, got {delta}")
    offset = landmark - current
    length = np.linalg.norm(offset, axis=-1, keepdims=True)
    step = np.minimum(delta, length) / np.where(length > 0, length, 1.0)
    return current + step * offset


def landmark_loss(q_values: torch.Tensor, tau: float, psi_pseudo: torch.Tensor | None,
                  psi_subgoals: torch.Tensor | None, epsilon: float,
                  valid_mask: torch.Tensor | np.ndarray | None = None, space: LossSpace = "psi",
                  pseudo_cells: torch.Tensor | np.ndarray | None = None,
                  subgoal_cells: torch.Tensor | np.ndarray | None = None) -> torch.Tensor:
    """HRGL's landmark loss ``E_s sum_g pi(g|s) max(0, dist(pseudo(s), g) - epsilon)``, ``pi = softmax(Q/tau)``.

    ``space="psi"``: ``dist = ||psi(pseudo) - psi(g)||`` from ``psi_pseudo (B, E)`` and ``psi_subgoals``
    ``(G, E)`` or ``(B, G, E)``. ``space="cell"``: squared Euclidean distance between ``pseudo_cells
    (B, 2)`` and ``subgoal_cells`` ``(G, 2)`` or ``(B, G, 2)``, and ``epsilon`` is in squared cells.
    As in :func:`~hrgl_bench.agents.hierarchy.adjacency.adjacency_loss`, actions past ``G`` have no penalty,
    ``valid_mask`` restricts the softmax, and only Q gets gradient.
    """
    if space == "psi":
        if psi_pseudo is None or psi_subgoals is None:
            raise ValueError("space='psi' needs psi_pseudo and psi_subgoals")
        distances = pairwise_distances(psi_pseudo.detach(), psi_subgoals.detach())
    elif space == "cell":
        if pseudo_cells is None or subgoal_cells is None:
            raise ValueError("space='cell' needs pseudo_cells and subgoal_cells")
        pseudo = torch.as_tensor(pseudo_cells, dtype=q_values.dtype, device=q_values.device)
        subgoals = torch.as_tensor(subgoal_cells, dtype=q_values.dtype, device=q_values.device)
        distances = pairwise_distances(pseudo, subgoals).pow(2)
    else:
        raise ValueError(f"space must be 'psi' or 'cell', got {space!r}")
    return policy_weighted_hinge(q_values, tau, distances, epsilon, valid_mask)

