"""ACHMP's adjacency network (paper section 3): a learned, differentiable proxy for k-step reachability.

The network psi maps a grid cell's normalised coordinates ``(row / (H - 1), col / (W - 1))`` to an
embedding in which the Euclidean distance reflects how many steps separate two cells. It is trained by
contrastive learning on the agent's own trajectories: two cells reached within ``k`` steps of each other
in one trajectory form a positive pair, two visited cells never seen that close form a negative pair.

Formulation decisions (HRAC is the reference for the constants, not for code):

* **Memory for every cell.** Positions are flat cell indices, so :class:`AdjacencyMemory` keeps a dense
  ``(H*W, H*W)`` boolean matrix. It costs ``(H*W)**2`` bytes (16 MiB on 64x64), where HRAC caps its
  matrix at 1500 states, which is too few for the larger maps.
* **Subsampled pairs.** The set of all pairs is quadratic, so each epoch samples a fixed number of
  pairs, balanced between positives and negatives, instead of HRAC's pass over every pair.
* **A DDQN adjacency loss.** HRAC penalises a differentiable actor's subgoal. A Q-learner has no
  actor, so the penalty is taken in expectation under its Boltzmann policy
  ``pi(g|s) = softmax(Q(s, .) / tau)``: ``L_adj = E_s sum_g pi(g|s) max(0, ||psi(s) - psi(g)|| - eps)``.
  The gradient reaches Q only, which moves probability mass (and hence Q) away from subgoals psi
  calls unreachable; psi is detached because it is trained by its own contrastive loss.
* **Non-spatial actions.** Subgoal actions come first in the Q vector; any trailing actions beyond
  the ``G`` rows of ``psi_subgoals`` (the "return and land" action) get zero penalty but keep their
  probability mass. A caller that prefers to penalise landing can pass the embedding of the nearest
  landing cell as one more subgoal row instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from hrgl_bench.agents.dqn.networks import build_mlp
from hrgl_bench.maps.graph import UNREACHABLE, bfs_distances, map_graph, reachable_cells
from hrgl_bench.maps.gridmap import GridMap, cell_of
from hrgl_bench.typed import check_fields

Shape = tuple[int, int]
Trajectories = np.ndarray | Sequence[np.ndarray]
Metrics = dict[str, float]

# Marks the unused tail of a trajectory in a padded (N, T) batch of variable-length trajectories.
PADDING = -1

# Rejection rounds for sampling negatives before enumerating them exactly; by then negatives are rare
# among visited pairs, so the exact list is small.
NEGATIVE_REJECTION_ROUNDS = 4


@dataclass(frozen=True)
class AdjacencyConfig:
    """Adjacency network, memory and training schedule. Defaults follow HRAC's discrete variant."""

    embedding_dim: int = 32  # size of the adjacency space psi maps into
    hidden: tuple[int, ...] = (128, 128, 128)  # hidden widths of the MLP 2 -> 128 -> 128 -> 128 -> 32
    delta_pos: float = 1.0  # positives are pulled closer than this distance
    delta_neg: float = 1.2  # negatives are pushed farther than this distance
    k_steps: int = 10  # cells reached within this many steps of each other in a trajectory are adjacent
    lr: float = 2e-4  # Adam learning rate
    batch_size: int = 64  # pairs per gradient step
    pretrain_after_steps: int = 50_000  # env steps of exploration before the first training
    pretrain_epochs: int = 50  # epochs of the first training
    retrain_every_steps: int = 50_000  # env steps between later trainings
    retrain_epochs: int = 25  # epochs of each later training
    pairs_per_epoch: int = 8192  # balanced pairs sampled per epoch, since all pairs are quadratic
    seed: int = 0  # seeds the network's initialisation and the pair sampling

    def __post_init__(self) -> None:
        check_fields(self)
        if not 0 < self.delta_pos < self.delta_neg:
            raise ValueError(f"need 0 < delta_pos < delta_neg, got {self.delta_pos} and {self.delta_neg}")
        positive = {"embedding_dim": self.embedding_dim, "k_steps": self.k_steps, "batch_size": self.batch_size,
                    "pairs_per_epoch": self.pairs_per_epoch, "lr": self.lr}
        for name, value in positive.items():
            if value <= 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if any(width <= 0 for width in self.hidden):
            raise ValueError(f"hidden widths must be positive, got {self.hidden}")
        counts = {"pretrain_after_steps": self.pretrain_after_steps, "pretrain_epochs": self.pretrain_epochs,
                  "retrain_every_steps": self.retrain_every_steps, "retrain_epochs": self.retrain_epochs}
        for name, value in counts.items():
            if value < 0:
                raise ValueError(f"{name} must not be negative, got {value}")

    @property
    def epsilon(self) -> float:
        """The adjacency margin: halfway between the positive and the negative margin (1.1 in HRAC)."""
        return 0.5 * (self.delta_pos + self.delta_neg)


# --- coordinates and the network ----------------------------------------------------------------------------

def _check_shape(shape: Shape) -> Shape:
    h, w = (int(v) for v in shape)
    if h <= 0 or w <= 0:
        raise ValueError(f"map shape must be positive, got {shape}")
    return h, w


def _as_cells(flat_cells: np.ndarray | Sequence[int] | torch.Tensor, num_cells: int) -> np.ndarray:
    if isinstance(flat_cells, torch.Tensor):
        flat_cells = flat_cells.detach().cpu().numpy()
    cells = np.asarray(flat_cells)
    if cells.size and not np.issubdtype(cells.dtype, np.integer):
        raise ValueError(f"cells must be integer flat indices, got dtype {cells.dtype}")
    cells = cells.astype(np.int64).reshape(-1)
    if cells.size and (cells.min() < 0 or cells.max() >= num_cells):
        raise ValueError(f"cell indices must lie in [0, {num_cells}), got range [{cells.min()}, {cells.max()}]")
    return cells


def cell_positions(flat_cells: np.ndarray | Sequence[int], shape: Shape) -> np.ndarray:
    """``(M, 2)`` float ``(row, col)`` of flat cell indices ``row * W + col``."""
    h, w = _check_shape(shape)
    rows, cols = cell_of(_as_cells(flat_cells, h * w), w)
    return np.stack([rows, cols], axis=-1).astype(np.float64)


def normalise_positions(positions: np.ndarray, shape: Shape) -> np.ndarray:
    """``(row, col)`` cell coordinates (fractional allowed) scaled to ``[0, 1]`` per axis, as float32."""
    h, w = _check_shape(shape)
    # A one-cell-wide axis has no extent; dividing by 1 keeps its coordinate at 0 instead of 0/0.
    scale = np.array([max(h - 1, 1), max(w - 1, 1)], dtype=np.float64)
    return (np.asarray(positions, dtype=np.float64).reshape(-1, 2) / scale).astype(np.float32)


def normalised_coordinates(flat_cells: np.ndarray | Sequence[int], shape: Shape) -> np.ndarray:
    """``(M, 2)`` float32 ``(row / (H - 1), col / (W - 1))`` of flat cell indices."""
    return normalise_positions(cell_positions(flat_cells, shape), shape)


def seeded_mlp(in_dim: int, hidden: Sequence[int], out_dim: int, seed: int) -> nn.Sequential:
    """:func:`build_mlp` initialised from ``seed`` without disturbing torch's global random stream."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return build_mlp(in_dim, hidden, out_dim)


class AdjacencyNetwork(nn.Module):
    """psi: normalised ``(row, col)`` -> adjacency-space embedding."""

    def __init__(self, embedding_dim: int = 32, hidden: Sequence[int] = (128, 128, 128), seed: int = 0):
        super().__init__()
        self.embedding_dim = int(embedding_dim)
        self.mlp = seeded_mlp(2, hidden, self.embedding_dim, seed)

    @classmethod
    def from_config(cls, config: AdjacencyConfig) -> AdjacencyNetwork:
        return cls(config.embedding_dim, config.hidden, config.seed)

    def forward(self, unit_coordinates: torch.Tensor) -> torch.Tensor:
        return self.mlp(unit_coordinates)

    def _device(self) -> torch.device:
        return next(self.parameters()).device

    def embed_positions(self, positions: np.ndarray, shape: Shape) -> torch.Tensor:
        """Embeddings of ``(M, 2)`` ``(row, col)`` cell coordinates; fractional ones (pseudo-landmarks,
        component centroids) are embedded where they lie between cells."""
        unit = torch.from_numpy(normalise_positions(positions, shape)).to(self._device())
        return self(unit)

    def embed_cells(self, flat_cells: np.ndarray | Sequence[int] | torch.Tensor, shape: Shape) -> torch.Tensor:
        """``(M, E)`` embeddings of flat cell indices on a map of ``shape``; keeps the autograd graph."""
        unit = torch.from_numpy(normalised_coordinates(_as_cells(flat_cells, shape[0] * shape[1]), shape))
        return self(unit.to(self._device()))


# --- the adjacency memory -----------------------------------------------------------------------------------

def _padded_batch(trajectories: Trajectories) -> np.ndarray:
    """Trajectories as an ``(N, T)`` int64 array, ragged ones padded at the end with :data:`PADDING`."""
    if isinstance(trajectories, np.ndarray):
        if trajectories.ndim not in (1, 2):
            raise ValueError(f"trajectories must be (N, T) or one (T,) array, got shape {trajectories.shape}")
        batch = trajectories[None] if trajectories.ndim == 1 else trajectories
        if batch.size and not np.issubdtype(batch.dtype, np.integer):
            raise ValueError(f"trajectory cells must be integers, got dtype {batch.dtype}")
        return batch.astype(np.int64)
    rows = [np.asarray(t).reshape(-1) for t in trajectories]
    for row in rows:
        if row.size and not np.issubdtype(row.dtype, np.integer):
            raise ValueError(f"trajectory cells must be integers, got dtype {row.dtype}")
    batch = np.full((len(rows), max((r.size for r in rows), default=0)), PADDING, dtype=np.int64)
    for n, row in enumerate(rows):
        batch[n, :row.size] = row
    return batch


class AdjacencyMemory:
    """Visited cells and the symmetric k-step adjacency matrix over every cell of one map.

    ``adjacency[i, j]`` is True once cells ``i != j`` were reached at most ``k_steps`` steps apart
    within one trajectory; it accumulates over the whole run and is never cleared, like HRAC's. The
    diagonal stays False: a cell is trivially adjacent to itself, and self-pairs carry no signal.
    """

    def __init__(self, shape: Shape, k_steps: int):
        self.shape = _check_shape(shape)
        if k_steps <= 0:
            raise ValueError(f"k_steps must be positive, got {k_steps}")
        self.k_steps = int(k_steps)
        self.num_cells = self.shape[0] * self.shape[1]
        self.visited = np.zeros(self.num_cells, dtype=bool)
        self.adjacency = np.zeros((self.num_cells, self.num_cells), dtype=bool)
        self._positives: np.ndarray | None = None  # flat indices of True entries, rebuilt after an add

    @property
    def num_visited(self) -> int:
        return int(self.visited.sum())

    @property
    def num_positive_pairs(self) -> int:
        """Unordered adjacent pairs."""
        return self._positive_flat().size // 2

    def add_trajectories(self, trajectories: Trajectories) -> None:
        """Record trajectories of flat cells: an ``(N, T)`` array (entries < 0 are trailing padding), one
        ``(T,)`` array, or a list of 1-D arrays of any lengths. Each must lie within one episode."""
        batch = _padded_batch(trajectories)
        valid = batch >= 0
        if batch[valid].size and batch[valid].max() >= self.num_cells:
            raise ValueError(f"cell index {batch[valid].max()} is outside the map's {self.num_cells} cells")
        self.visited[batch[valid]] = True
        for offset in range(1, min(self.k_steps, batch.shape[1] - 1) + 1):
            earlier, later = batch[:, :-offset], batch[:, offset:]
            keep = (earlier >= 0) & (later >= 0) & (earlier != later)
            a, b = earlier[keep], later[keep]
            self.adjacency[a, b] = True
            self.adjacency[b, a] = True
        self._positives = None

    def load(self, visited: np.ndarray, adjacency_bits: np.ndarray) -> None:
        """The visited cells and the adjacency matrix of a checkpoint (packed by ``np.packbits``)."""
        cells = self.num_cells
        self.visited[:] = visited
        self.adjacency[:] = np.unpackbits(adjacency_bits, count=cells * cells).reshape(cells, cells)
        self._positives = None

    def _positive_flat(self) -> np.ndarray:
        # Both orientations of each pair are listed, so a uniform draw from this list is uniform over
        # unordered pairs.
        if self._positives is None:
            self._positives = np.flatnonzero(self.adjacency)
        return self._positives

    def _sample_negatives(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Up to ``n`` uniform draws of visited, distinct, non-adjacent ordered pairs (fewer only if none)."""
        cells = np.flatnonzero(self.visited)
        empty = np.zeros(0, dtype=np.int64)
        if cells.size < 2 or n <= 0:
            return empty, empty
        found_a, found_b, count = [], [], 0
        for _ in range(NEGATIVE_REJECTION_ROUNDS):
            a = rng.choice(cells, size=2 * n)
            b = rng.choice(cells, size=2 * n)
            keep = (a != b) & ~self.adjacency[a, b]
            found_a.append(a[keep])
            found_b.append(b[keep])
            count += int(keep.sum())
            if count >= n:
                break
        if count < n:
            # Negatives are rare among visited pairs: list them exactly and draw the rest from the list.
            candidates = ~self.adjacency[np.ix_(cells, cells)]
            np.fill_diagonal(candidates, False)
            flat = np.flatnonzero(candidates)
            if flat.size:
                pick = rng.choice(flat, size=n - count)
                found_a.append(cells[pick // cells.size])
                found_b.append(cells[pick % cells.size])
        a, b = np.concatenate(found_a)[:n], np.concatenate(found_b)[:n]
        return a.astype(np.int64), b.astype(np.int64)

    def sample_pairs(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``n`` pairs ``(i, j, y)`` in random order: half positives (``y = 1``, adjacent) and half
        negatives (``y = 0``, both visited, not adjacent), drawn uniformly with replacement. When one
        class is empty all ``n`` come from the other. Raises ValueError when there is no pair at all."""
        positives = self._positive_flat()
        wanted_negatives = n - n // 2 if positives.size else n
        neg_i, neg_j = self._sample_negatives(wanted_negatives, rng)
        n_pos = n - neg_i.size if positives.size else 0
        if n_pos + neg_i.size == 0 and n > 0:
            raise ValueError("the adjacency memory holds no pairs yet: it needs two distinct visited cells")
        pick = rng.choice(positives, size=n_pos) if n_pos else np.zeros(0, dtype=np.int64)
        i = np.concatenate([pick // self.num_cells, neg_i])
        j = np.concatenate([pick % self.num_cells, neg_j])
        y = np.concatenate([np.ones(n_pos, dtype=np.float32), np.zeros(neg_i.size, dtype=np.float32)])
        order = rng.permutation(i.size)
        return i[order], j[order], y[order]


# --- losses -------------------------------------------------------------------------------------------------

def contrastive_loss(d: torch.Tensor, y: torch.Tensor, delta_pos: float, delta_neg: float) -> torch.Tensor:
    """Mean of ``y max(0, d - delta_pos) + (1 - y) max(0, delta_neg - d)`` over pairs."""
    y = y.to(d.dtype)
    pull = torch.clamp(d - delta_pos, min=0.0)
    push = torch.clamp(delta_neg - d, min=0.0)
    return (y * pull + (1.0 - y) * push).mean()


def pairwise_distances(points: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """``(B, G)`` Euclidean distances from ``points (B, D)`` to shared ``targets (G, D)`` or per-row
    ``targets (B, G, D)``."""
    if points.ndim != 2 or targets.ndim not in (2, 3):
        raise ValueError(f"expected points (B, D) and targets (G, D) or (B, G, D), got {tuple(points.shape)} "
                         f"and {tuple(targets.shape)}")
    return torch.linalg.vector_norm(points[:, None, :] - targets, dim=-1)


def _expand_mask(mask: torch.Tensor | np.ndarray, shape: tuple[int, int], device: torch.device) -> torch.Tensor:
    mask = torch.as_tensor(mask, dtype=torch.bool, device=device)
    if mask.shape not in (shape, shape[1:]):
        raise ValueError(f"valid_mask must be ({shape[1]},) or {shape}, got {tuple(mask.shape)}")
    return mask.expand(shape)


def policy_weighted_hinge(q_values: torch.Tensor, tau: float, distances: torch.Tensor, epsilon: float,
                          valid_mask: torch.Tensor | np.ndarray | None = None) -> torch.Tensor:
    """``E_s sum_a pi(a|s) max(0, distances[s, a] - epsilon)`` with ``pi = softmax(Q / tau)``.

    ``distances`` is ``(B, G)`` for the first ``G`` actions; later actions carry no penalty but keep
    their probability. ``valid_mask`` (``(A,)`` or ``(B, A)``) removes actions the policy cannot take
    from the softmax. The distances are detached, so the gradient reaches ``q_values`` only.
    """
    if q_values.ndim != 2 or distances.ndim != 2 or distances.shape[0] != q_values.shape[0]:
        raise ValueError(f"expected q_values (B, A) and distances (B, G), got {tuple(q_values.shape)} and "
                         f"{tuple(distances.shape)}")
    num_targets = distances.shape[1]
    if num_targets > q_values.shape[1]:
        raise ValueError(f"{num_targets} subgoal targets for only {q_values.shape[1]} actions")
    if tau <= 0:
        raise ValueError(f"tau must be positive, got {tau}")
    logits = q_values / tau
    if valid_mask is not None:
        mask = _expand_mask(valid_mask, tuple(q_values.shape), q_values.device)
        if not bool(mask.any(dim=1).all()):
            raise ValueError("valid_mask leaves a state with no valid action")
        logits = logits.masked_fill(~mask, float("-inf"))
    pi = torch.softmax(logits, dim=1)
    penalty = torch.clamp(distances.detach().to(pi.dtype) - epsilon, min=0.0)
    return (pi[:, :num_targets] * penalty).sum(dim=1).mean()


def adjacency_loss(q_values: torch.Tensor, tau: float, psi_state: torch.Tensor, psi_subgoals: torch.Tensor,
                   epsilon: float, valid_mask: torch.Tensor | np.ndarray | None = None) -> torch.Tensor:
    """ACHMP's soft constraint for a DDQN: ``E_s sum_g pi(g|s) max(0, ||psi(s) - psi(g)|| - epsilon)``.

    ``q_values (B, A)``; ``psi_state (B, E)``; ``psi_subgoals (G, E)`` shared by the batch or
    ``(B, G, E)`` per state, for the first ``G <= A`` actions. Actions past ``G`` (the "return and land"
    action) have zero penalty. ``epsilon`` is ``(delta_pos + delta_neg) / 2``. Only Q gets gradient.
    """
    distances = pairwise_distances(psi_state.detach(), psi_subgoals.detach())
    return policy_weighted_hinge(q_values, tau, distances, epsilon, valid_mask)


def adjacency_mask(psi_state: torch.Tensor, psi_subgoals: torch.Tensor, epsilon: float) -> torch.Tensor:
    """``(B, G)`` bool: subgoals psi predicts adjacent (``distance < epsilon``), for the hard-mask ablation.

    Every state keeps at least its nearest subgoal in psi-space, so the policy always has a choice.
    Non-spatial actions (landing) are not covered; the caller appends them as always valid.
    """
    with torch.no_grad():
        distances = pairwise_distances(psi_state, psi_subgoals)
        mask = distances < epsilon
        mask[torch.arange(distances.shape[0]), distances.argmin(dim=1)] = True
    return mask


# --- training -----------------------------------------------------------------------------------------------

class AdjacencyTrainer:
    """Owns psi, its memory and its optimiser, and trains psi on HRAC's schedule.

    The first training (``pretrain_epochs``) waits for ``pretrain_after_steps`` env steps of exploration;
    later ones (``retrain_epochs``) follow every ``retrain_every_steps`` steps after the previous one.
    """

    def __init__(self, shape: Shape, config: AdjacencyConfig | None = None):
        self.config = config or AdjacencyConfig()
        self.shape = _check_shape(shape)
        self.network = AdjacencyNetwork.from_config(self.config)
        self.memory = AdjacencyMemory(self.shape, self.config.k_steps)
        self.optimizer = torch.optim.Adam(self.network.parameters(), lr=self.config.lr)
        self.rng = np.random.default_rng(self.config.seed)
        self.env_steps = 0
        self.last_trained_at: int | None = None
        self.epochs_trained = 0
        cells = np.arange(self.memory.num_cells)
        self._unit = torch.from_numpy(normalised_coordinates(cells, self.shape))

    @property
    def epsilon(self) -> float:
        return self.config.epsilon

    def observe(self, trajectories: Trajectories, env_steps: int) -> None:
        """Record finished trajectory segments; ``env_steps`` is the run's env-step count so far."""
        self.memory.add_trajectories(trajectories)
        self.env_steps = max(self.env_steps, int(env_steps))

    def epochs_due(self, env_steps: int) -> int:
        """Epochs the schedule asks for at ``env_steps`` (0 when no training is due)."""
        cfg = self.config
        if self.last_trained_at is None:
            return cfg.pretrain_epochs if env_steps >= cfg.pretrain_after_steps else 0
        return cfg.retrain_epochs if env_steps - self.last_trained_at >= cfg.retrain_every_steps else 0

    def maybe_train(self, env_steps: int) -> Metrics | None:
        """Train when the schedule says so and the memory has pairs; None when nothing was trained."""
        epochs = self.epochs_due(env_steps)
        if epochs == 0 or self.memory.num_visited < 2:
            return None
        metrics = self.train_epochs(epochs)
        self.last_trained_at = int(env_steps)
        return metrics

    def _pair_distances(self, i: np.ndarray, j: np.ndarray) -> torch.Tensor:
        both = self.network(torch.cat([self._unit[i], self._unit[j]]))
        return torch.linalg.vector_norm(both[:i.size] - both[i.size:], dim=-1)

    def _train_epoch(self, i: np.ndarray, j: np.ndarray, y: np.ndarray) -> float:
        cfg = self.config
        target = torch.from_numpy(y)
        total = 0.0
        for start in range(0, i.size, cfg.batch_size):
            part = slice(start, start + cfg.batch_size)
            d = self._pair_distances(i[part], j[part])
            loss = contrastive_loss(d, target[part], cfg.delta_pos, cfg.delta_neg)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            total += float(loss.detach()) * d.shape[0]
        return total / max(i.size, 1)

    def train_epochs(self, n: int) -> Metrics:
        """Run ``n`` epochs, each on ``pairs_per_epoch`` freshly sampled balanced pairs.

        Returns the last epoch's mean training loss and, measured after the update on that epoch's pairs,
        the mean psi-distance of positives and of negatives (NaN for a class that was absent).
        """
        self.network.train()
        loss, i, j, y = float("nan"), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32)
        for _ in range(n):
            i, j, y = self.memory.sample_pairs(self.config.pairs_per_epoch, self.rng)
            loss = self._train_epoch(i, j, y)
        self.epochs_trained += n
        with torch.no_grad():
            d = self._pair_distances(i, j).numpy()
        positive = y > 0.5
        return {
            "adjacency_loss": loss,
            "positive_distance": float(d[positive].mean()) if positive.any() else float("nan"),
            "negative_distance": float(d[~positive].mean()) if (~positive).any() else float("nan"),
            "epochs": float(n),
            "positive_pairs": float(self.memory.num_positive_pairs),
        }

    def state_dict(self) -> dict:
        """psi, its optimiser, the memory and the schedule: everything to resume training exactly."""
        return {"network": self.network.state_dict(), "optimizer": self.optimizer.state_dict(),
                "visited": self.memory.visited.copy(), "adjacency": np.packbits(self.memory.adjacency),
                "rng": self.rng.bit_generator.state, "env_steps": self.env_steps,
                "last_trained_at": self.last_trained_at, "epochs_trained": self.epochs_trained}

    def load_state_dict(self, state: dict) -> None:
        self.network.load_state_dict(state["network"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.memory.load(state["visited"], state["adjacency"])
        self.rng.bit_generator.state = state["rng"]
        self.env_steps = int(state["env_steps"])
        self.last_trained_at = state["last_trained_at"]
        self.epochs_trained = int(state["epochs_trained"])

    def embed_cells(self, flat_cells: np.ndarray | Sequence[int]) -> torch.Tensor:
        """Detached ``(M, E)`` embeddings of flat cells, for losses and planning."""
        with torch.no_grad():
            return self.network.embed_cells(flat_cells, self.shape)


# --- evaluation against the map's true reachability ---------------------------------------------------------

def adjacency_accuracy(network: AdjacencyNetwork, gmap: GridMap, k: int, sample_pairs: int = 2000,
                       rng: np.random.Generator | int | None = None, *, epsilon: float = AdjacencyConfig().epsilon,
                       num_sources: int = 64) -> float:
    """HRAC's adjacency test on the true map: balanced accuracy of ``||psi_i - psi_j|| < epsilon`` against
    ``BFS distance(i, j) <= k``, over pairs of distinct cells reachable from a landing zone.

    ``sample_pairs`` pairs are drawn from ``num_sources`` random source cells, half truly adjacent and
    half not (without replacement where the class allows), and the result is the mean of the two
    classes' accuracies, so chance is 0.5 however rare adjacent pairs are on a big map. A class with no
    pair (a map too small for any distance > k) is left out of the mean.
    """
    rng = np.random.default_rng(rng)
    h, w = gmap.shape
    cells = np.flatnonzero(reachable_cells(gmap))
    if cells.size < 2:
        raise ValueError("the map needs two reachable cells to test adjacency")
    sources = rng.choice(cells, size=min(num_sources, cells.size), replace=False)
    graph = map_graph(gmap)
    dist = np.stack([bfs_distances(graph, source) for source in sources])
    accuracies = []
    for truth in (True, False):
        # A pair with no path between its cells is neither adjacent nor far: it is left out of both classes.
        candidates = np.flatnonzero((dist >= 1) & (dist <= k) if truth else (dist > k) & (dist != UNREACHABLE))
        if candidates.size == 0:
            continue
        take = sample_pairs // 2
        pick = rng.choice(candidates, size=take, replace=take > candidates.size)
        i, j = sources[pick // (h * w)], pick % (h * w)
        with torch.no_grad():
            d = torch.linalg.vector_norm(network.embed_cells(i, (h, w)) - network.embed_cells(j, (h, w)), dim=-1)
        predicted = (d < epsilon).cpu().numpy()
        accuracies.append(float(np.mean(predicted == truth)))
    return float(np.mean(accuracies))
