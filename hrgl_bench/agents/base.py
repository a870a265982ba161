"""What every policy implements, learned or classical, so the runner can evaluate any of them.

A method written outside the package implements the same protocols; :mod:`hrgl_bench.agents.external` documents
them for it, with what its constructor is given and how a run loads it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.coverage import CoverageTracker
from hrgl_bench.maps.gridmap import GridMap

if TYPE_CHECKING:  # the learner imports torch; a policy that does not learn needs none
    from hrgl_bench.agents.dqn.learner import DoubleDQN


@runtime_checkable
class GridState(Protocol):
    """The batched task state a policy may read: the grid core and the MuJoCo variant both expose it.

    Learned agents read only the observation; classical planners read the map and this state, as a
    practitioner's planner with a full map would.
    """

    config: TaskConfig
    map: GridMap
    num_envs: int
    num_actions: int
    pos: np.ndarray
    """(N,) int64: each env's flat cell, ``row * width + col``."""
    battery: np.ndarray
    coverage: CoverageTracker

    def action_masks(self) -> np.ndarray:
        """(N, A) bool: the actions the task's ``action_mask`` rule allows now (:mod:`hrgl_bench.envs.masks`)."""

    def budget(self) -> np.ndarray:
        """(N,) whole actions the return rule budgets for: the battery, or the steps left before ``max_steps``
        where fewer (and, in the MuJoCo task, what the energy actually spent leaves)."""


@runtime_checkable
class Policy(Protocol):
    name: str

    def begin_episodes(self, state: GridState, envs: np.ndarray) -> None:
        """Called after ``envs`` were reset, before their first action."""

    def act(self, obs: dict[str, np.ndarray], state: GridState, explore: bool = False) -> np.ndarray:
        """One action per env, shape (N,), int64."""


@runtime_checkable
class LearningAgent(Policy, Protocol):
    """A policy that trains: besides acting, it exposes its Double-DQN learners, so a benchmark or a loader
    can reach them without knowing the agent's inner structure."""

    learns: bool

    def learners(self) -> dict[str, DoubleDQN]:
        """Its learners by level name, the one that updates most first."""


class RandomPolicy:
    """Uniform random actions: the floor of every results table."""

    name = "random"

    def __init__(self, seed: int = 0):
        self._rng = np.random.default_rng(seed)

    def begin_episodes(self, state: GridState, envs: np.ndarray) -> None:
        return None

    def act(self, obs: dict[str, np.ndarray], state: GridState, explore: bool = False) -> np.ndarray:
        return self._rng.integers(0, state.num_actions, size=state.num_envs, dtype=np.int64)
