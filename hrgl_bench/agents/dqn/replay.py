"""A preallocated, dict-observation replay buffer with per-transition discounts.

Every observation key gets its own numpy array in its own dtype, so 0/1 local crops stay uint8 (a
quarter of float32's memory) until :func:`~hrgl_bench.agents.dqn.networks.flatten_obs` converts a sampled
batch. Next observations are stored explicitly rather than recovered from the following row: vector
envs autoreset, and a high level's SMDP transitions span a variable number of env steps, so "the
next row" is not the next observation.

``discount`` is the factor in front of the bootstrapped value, ``r + discount * (1 - done) * Q'``.
A flat agent stores ``gamma``; an option that ran ``k`` steps stores ``gamma ** k`` alongside its
accumulated (discounted) reward.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from hrgl_bench.agents.dqn.networks import ObsSpec


@dataclass(frozen=True)
class Batch:
    """A sampled minibatch as torch tensors; observation dtypes are those of the buffer."""

    obs: dict[str, torch.Tensor]
    action: torch.Tensor  # int64 (B,)
    reward: torch.Tensor  # float32 (B,)
    next_obs: dict[str, torch.Tensor]
    done: torch.Tensor  # float32 (B,), 1.0 where the transition ended in a true termination
    discount: torch.Tensor  # float32 (B,), the bootstrap factor (gamma ** duration)
    indices: np.ndarray  # int64 (B,), buffer rows, for callers that relabel or look up extra data
    next_mask: torch.Tensor | None = None  # bool (B, A): actions allowed in next_obs (None: all)

    def __len__(self) -> int:
        return int(self.action.shape[0])

    def to(self, device: torch.device | str) -> Batch:
        def move(d: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
            return {k: v.to(device, non_blocking=True) for k, v in d.items()}

        return Batch(
            obs=move(self.obs),
            action=self.action.to(device),
            reward=self.reward.to(device),
            next_obs=move(self.next_obs),
            done=self.done.to(device),
            discount=self.discount.to(device),
            indices=self.indices,
            next_mask=None if self.next_mask is None else self.next_mask.to(device),
        )


def _column(value: np.ndarray | float | bool, rows: int, dtype: type, name: str) -> np.ndarray:
    """A (rows,) array from a per-row array or a scalar broadcast to every row."""
    array = np.asarray(value)
    if array.ndim == 0:
        return np.full(rows, array, dtype=dtype)
    array = array.reshape(-1) if array.shape == (rows, 1) else array
    if array.shape != (rows,):
        raise ValueError(f"{name}: expected shape ({rows},), got {np.shape(value)}")
    return array.astype(dtype, copy=False)


class ReplayBuffer:
    """Circular buffer of (obs, action, reward, next_obs, done, discount) for a fixed :class:`ObsSpec`."""

    def __init__(self, spec: ObsSpec, capacity: int, num_actions: int | None = None) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.spec = spec
        self.capacity = int(capacity)
        self.obs = {k.name: np.zeros((self.capacity, *k.shape), dtype=k.dtype) for k in spec.keys}
        self.next_obs = {k.name: np.zeros((self.capacity, *k.shape), dtype=k.dtype) for k in spec.keys}
        self.action = np.zeros(self.capacity, dtype=np.int64)
        self.reward = np.zeros(self.capacity, dtype=np.float32)
        self.done = np.zeros(self.capacity, dtype=bool)
        self.discount = np.zeros(self.capacity, dtype=np.float32)
        # The actions allowed in each next state, so a Double-DQN target maximises over those only.
        self.next_mask = None if num_actions is None else np.ones((self.capacity, int(num_actions)), dtype=bool)
        self.pos = 0  # next row to write
        self.size = 0  # rows holding data

    def __len__(self) -> int:
        return self.size

    def next_rows(self, count: int) -> np.ndarray:
        """The rows the next ``count`` (<= capacity) added transitions will occupy, so a caller can keep data of
        its own beside them (the hierarchy's pseudo-landmarks)."""
        return (self.pos + np.arange(count)) % self.capacity

    @property
    def nbytes(self) -> int:
        """Memory held by the preallocated arrays (it is all allocated up front)."""
        arrays = [*self.obs.values(), *self.next_obs.values(), self.action, self.reward, self.done, self.discount]
        if self.next_mask is not None:
            arrays.append(self.next_mask)
        return sum(a.nbytes for a in arrays)

    def _checked_obs(self, obs: Mapping[str, np.ndarray], rows: int, what: str) -> dict[str, np.ndarray]:
        out = {}
        for key in self.spec.keys:
            if key.name not in obs:
                raise KeyError(f"{what} lacks key {key.name!r}; spec is [{self.spec.describe()}]")
            array = np.asarray(obs[key.name])
            if array.shape != (rows, *key.shape):
                raise ValueError(f"{what}[{key.name!r}]: expected shape {(rows, *key.shape)}, got {array.shape}")
            # float64 -> float32 is fine; float -> uint8 would silently truncate, so refuse it.
            if not np.can_cast(array.dtype, key.dtype, casting="same_kind"):
                raise TypeError(f"{what}[{key.name!r}]: cannot store {array.dtype} as {key.dtype}")
            out[key.name] = array
        return out

    def add_batch(
        self,
        obs: Mapping[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: Mapping[str, np.ndarray],
        done: np.ndarray,
        discount: np.ndarray | float,
        next_mask: np.ndarray | None = None,
    ) -> None:
        """Appends N transitions (row i of every argument is one transition), overwriting the oldest.

        ``done`` is termination only: a time-limit truncation must be stored with ``done=False`` so
        the value bootstraps. ``discount`` may be a scalar (e.g. gamma) or one value per row.
        ``next_mask`` (N, A) bool are the actions allowed in each next state (all when None); it needs a
        buffer made with ``num_actions``.
        """
        rows = int(np.shape(action)[0])
        if rows == 0:
            return
        columns = {
            "action": _column(action, rows, np.int64, "action"),
            "reward": _column(reward, rows, np.float32, "reward"),
            "done": _column(done, rows, bool, "done"),
            "discount": _column(discount, rows, np.float32, "discount"),
        }
        if next_mask is not None:
            if self.next_mask is None:
                raise ValueError("this replay buffer keeps no action masks (made without num_actions)")
            next_mask = np.asarray(next_mask, dtype=bool)
            if next_mask.shape != (rows, self.next_mask.shape[1]):
                raise ValueError(f"next_mask: expected shape {(rows, self.next_mask.shape[1])}, "
                                 f"got {next_mask.shape}")
        obs_in = self._checked_obs(obs, rows, "obs")
        next_in = self._checked_obs(next_obs, rows, "next_obs")
        # More rows than capacity: only the newest `capacity` survive, exactly as if added one by one.
        skip = max(0, rows - self.capacity)
        kept = rows - skip
        first = min(kept, self.capacity - self.pos)  # rows before wrapping around
        spans = [(self.pos, skip, first), (0, skip + first, kept - first)]
        for dest, src, count in spans:
            if count == 0:
                continue
            window = slice(dest, dest + count)
            source = slice(src, src + count)
            for name, array in obs_in.items():
                self.obs[name][window] = array[source]
            for name, array in next_in.items():
                self.next_obs[name][window] = array[source]
            self.action[window] = columns["action"][source]
            self.reward[window] = columns["reward"][source]
            self.done[window] = columns["done"][source]
            self.discount[window] = columns["discount"][source]
            if self.next_mask is not None:
                self.next_mask[window] = True if next_mask is None else next_mask[source]
        self.pos = (self.pos + kept) % self.capacity
        self.size = min(self.size + kept, self.capacity)

    def sample_indices(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform row indices, with replacement (so small buffers can still fill a batch)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        return rng.integers(0, self.size, size=batch_size, dtype=np.int64)

    def get(self, indices: np.ndarray) -> Batch:
        """The transitions at ``indices`` as torch tensors (fancy indexing copies once; no second copy)."""
        idx = np.asarray(indices, dtype=np.int64)
        return Batch(
            obs={k: torch.from_numpy(v[idx]) for k, v in self.obs.items()},
            action=torch.from_numpy(self.action[idx]),
            reward=torch.from_numpy(self.reward[idx]),
            next_obs={k: torch.from_numpy(v[idx]) for k, v in self.next_obs.items()},
            done=torch.from_numpy(self.done[idx].astype(np.float32)),
            discount=torch.from_numpy(self.discount[idx]),
            indices=idx,
            next_mask=None if self.next_mask is None else torch.from_numpy(self.next_mask[idx]),
        )

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        return self.get(self.sample_indices(batch_size, rng))

    def state_dict(self) -> dict[str, Any]:
        """Filled rows as torch tensors plus the write cursor; loads with ``torch.load(weights_only=True)``."""

        def rows(array: np.ndarray) -> torch.Tensor:
            # clone: torch.save writes a view's whole storage, which would be the full preallocation.
            return torch.from_numpy(array[: self.size]).clone()

        return {
            "spec": self.spec.to_dict(),
            "capacity": self.capacity,
            "pos": self.pos,
            "size": self.size,
            "obs": {k: rows(v) for k, v in self.obs.items()},
            "next_obs": {k: rows(v) for k, v in self.next_obs.items()},
            "action": rows(self.action),
            "reward": rows(self.reward),
            "done": rows(self.done),
            "discount": rows(self.discount),
            **({} if self.next_mask is None else {"next_mask": rows(self.next_mask)}),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        spec = ObsSpec.from_dict(state["spec"])
        if spec != self.spec:
            diffs = "; ".join(self.spec.differences(spec, "this buffer", "the saved buffer"))
            raise ValueError(f"replay buffer layout differs: {diffs}")
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"replay capacity {state['capacity']} saved, {self.capacity} here")
        size = int(state["size"])
        for name in self.obs:
            self.obs[name][:size] = state["obs"][name].numpy()
            self.next_obs[name][:size] = state["next_obs"][name].numpy()
        self.action[:size] = state["action"].numpy()
        self.reward[:size] = state["reward"].numpy()
        self.done[:size] = state["done"].numpy()
        self.discount[:size] = state["discount"].numpy()
        if self.next_mask is not None and "next_mask" in state:
            self.next_mask[:size] = state["next_mask"].numpy()
        self.pos = int(state["pos"])
        self.size = size
