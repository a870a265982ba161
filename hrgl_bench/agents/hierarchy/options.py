"""The hierarchy's per-env option bookkeeping, one :class:`OptionState` per batched state it acts in.

Training and evaluation cores each get their own: :class:`OptionStore` keeps them by the state object itself
(weakly, so a finished evaluation core's bookkeeping goes with it), not by ``id(state)``, which a later core
may reuse.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hrgl_bench.agents.base import GridState
from hrgl_bench.agents.dqn.networks import ObsSpec
from hrgl_bench.agents.hierarchy.diagnostics import DecisionTally


@dataclass
class OptionState:
    """Per-env option bookkeeping for one batched core (training and evaluation cores each get one)."""

    n: int
    hl_spec: ObsSpec
    max_len: int
    subgoal: np.ndarray = field(init=False)
    hl_action: np.ndarray = field(init=False)
    returning: np.ndarray = field(init=False)
    option_steps: np.ndarray = field(init=False)
    option_return: np.ndarray = field(init=False)
    needs_decision: np.ndarray = field(init=False)
    pseudo: np.ndarray = field(init=False)
    hl_obs: dict[str, np.ndarray] = field(init=False)
    trajectory: np.ndarray = field(init=False)
    length: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n = self.n
        self.subgoal = np.zeros(n, dtype=np.int64)
        self.hl_action = np.zeros(n, dtype=np.int64)
        self.returning = np.zeros(n, dtype=bool)
        self.option_steps = np.zeros(n, dtype=np.int32)
        self.acted = np.zeros(n, dtype=np.int32)  # actions since the option began, counted by act()
        self.option_return = np.zeros(n, dtype=np.float64)
        self.needs_decision = np.ones(n, dtype=bool)
        self.decided = np.zeros(n, dtype=bool)  # the episode's current option came from a high-level decision
        self.pseudo = np.full((n, 2), np.nan, dtype=np.float32)
        self.hl_obs = {k.name: np.zeros((n, *k.shape), dtype=k.dtype) for k in self.hl_spec.keys}
        self.trajectory = np.zeros((n, self.max_len), dtype=np.int64)
        self.length = np.zeros(n, dtype=np.int64)
        self.last_low_obs: dict[str, np.ndarray] | None = None
        self.last_low_action = np.zeros(n, dtype=np.int64)
        self.scripted = np.zeros(n, dtype=bool)
        self.last_low_mask: np.ndarray | None = None
        self.sensor: np.ndarray | None = None  # (H*W, F) camera cells per cell, for the flight home
        self.hindsight: OptionHistory | None = None
        self.decision_distance = np.zeros(n, dtype=np.int64)  # BFS steps to the subgoal when it was chosen
        self.limit = np.zeros(n, dtype=np.int64)  # steps after which the current option ends short of its subgoal
        self.inner: InnerSteps | None = None  # the option's intermediate high-level states (intra_option)
        self.tally = DecisionTally()  # what this core's decisions and options did (diagnostics)


@dataclass
class OptionHistory:
    """The current option's low-level steps per env, kept for hindsight relabelling at its end."""

    local: np.ndarray
    next_local: np.ndarray
    battery: np.ndarray
    next_battery: np.ndarray
    pos: np.ndarray
    next_pos: np.ndarray
    action: np.ndarray
    next_mask: np.ndarray
    count: np.ndarray

    @classmethod
    def allocate(cls, n: int, horizon: int, local_shape: tuple[int, ...], num_actions: int) -> OptionHistory:
        local = np.zeros((n, horizon, *local_shape), dtype=np.uint8)
        battery = np.zeros((n, horizon, 1), dtype=np.float32)
        cells = np.zeros((n, horizon), dtype=np.int64)
        return cls(local, local.copy(), battery, battery.copy(), cells, cells.copy(), cells.copy(),
                   np.ones((n, horizon, num_actions), dtype=bool), np.zeros(n, dtype=np.int64))

    def record(self, rows: np.ndarray, obs: dict, next_obs: dict, pos: np.ndarray, next_pos: np.ndarray,
               action: np.ndarray, next_mask: np.ndarray) -> None:
        keep = self.count[rows] < self.local.shape[1]
        rows, slot = rows[keep], self.count[rows[keep]]
        self.local[rows, slot] = obs["local"][keep]
        self.next_local[rows, slot] = next_obs["local"][keep]
        self.battery[rows, slot] = obs["battery"][keep]
        self.next_battery[rows, slot] = next_obs["battery"][keep]
        self.pos[rows, slot] = pos[keep]
        self.next_pos[rows, slot] = next_pos[keep]
        self.action[rows, slot] = action[keep]
        self.next_mask[rows, slot] = next_mask[keep]
        self.count[rows] += 1


@dataclass
class InnerSteps:
    """Per env, the high-level observation after each of the current option's first ``horizon - 1`` steps and the
    reward of each of its steps, for the intra-option SMDP transitions."""

    obs: dict[str, np.ndarray]
    reward: np.ndarray

    @classmethod
    def allocate(cls, n: int, horizon: int, spec: ObsSpec) -> InnerSteps:
        return cls({k.name: np.zeros((n, horizon, *k.shape), dtype=k.dtype) for k in spec.keys},
                   np.zeros((n, horizon), dtype=np.float64))

    def record(self, steps: np.ndarray, reward: np.ndarray, next_obs: dict[str, np.ndarray]) -> None:
        """Step ``steps[i]`` (0-based, before counting it) of env i's option earned ``reward[i]`` and led to
        ``next_obs`` row i; steps past the buffer (return options) are not kept."""
        rows = np.flatnonzero(steps < self.reward.shape[1])
        slot = steps[rows]
        self.reward[rows, slot] = reward[rows]
        for key, buffer in self.obs.items():
            buffer[rows, slot] = next_obs[key][rows]

    def transitions(self, rows: np.ndarray, lengths: np.ndarray, gamma: float
                    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """For options of ``lengths`` L in ``rows``: (env row, t, s_t, return from t, discount gamma^(L-t)) for
        every intermediate t = 1..L-1, flattened."""
        env = np.repeat(rows, np.maximum(lengths - 1, 0))
        start = np.concatenate([np.arange(1, int(n)) for n in lengths]) if len(lengths) else np.zeros(0, np.int64)
        length = np.repeat(lengths, np.maximum(lengths - 1, 0))
        obs = {key: buffer[env, start - 1] for key, buffer in self.obs.items()}  # obs after step t - 1 = s_t
        horizon = self.reward.shape[1]
        offsets = np.arange(horizon)
        # sum over i in [t, L) of gamma^(i - t) r_i, by a masked weighted sum over the buffer's steps.
        weights = np.where((offsets[None, :] >= start[:, None]) & (offsets[None, :] < length[:, None]),
                           gamma ** np.maximum(offsets[None, :] - start[:, None], 0), 0.0)
        returns = (weights * self.reward[env]).sum(axis=1)
        return env, start, obs, returns, gamma ** (length - start).astype(np.float64)


def live_envs(state: GridState) -> np.ndarray:
    """(N,) bool: envs whose episode is running (states without a ``done`` flag: all)."""
    done = getattr(state, "done", None)
    return np.ones(state.num_envs, dtype=bool) if done is None else ~np.asarray(done, dtype=bool)


def remaining_budget(state: GridState) -> np.ndarray:
    """(N,) actions each env may still take (the battery, or fewer before ``max_steps``)."""
    budget = getattr(state, "budget", None)
    return np.asarray(budget() if budget is not None else state.battery)

class OptionStore:
    """The :class:`OptionState` of each batched state an agent acts in, made on first use."""

    def __init__(self, make: Callable[[GridState], OptionState]):
        self._make = make
        self._states: weakref.WeakKeyDictionary[GridState, OptionState] = weakref.WeakKeyDictionary()

    def of(self, state: GridState) -> tuple[OptionState, bool]:
        """The bookkeeping of ``state``, and whether it was made now (a new state, or one whose env count
        changed)."""
        options = self._states.get(state)
        if options is not None and options.n == state.num_envs:
            return options, False
        options = self._make(state)
        self._states[state] = options
        return options, True
