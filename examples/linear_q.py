"""A learned method to copy: linear Q-learning over the observation, with the task's action mask.

Run it beside the built-in methods (from the checkout)::

    .venv/bin/hrgl-bench run --suite urban --profile smoke --method examples/linear_q.py:LinearQ

It reads only what a learned agent should: the observation (``local``, ``global``, ``battery``, ``position``)
and the action mask (``state.action_masks()``). It needs nothing but numpy. The job trains it on the suite's
budget (``observe`` and ``update`` every lockstep step), saves ``state_dict()`` as the job's ``checkpoint.pt``
and scores it on the suite's final episodes. It is a starting point, not a strong method: one weight vector per
action cannot plan a tour. The protocol is documented in ``hrgl_bench/agents/external.py``.

In a suite file its parameters are its ``Config``'s fields, checked key by key::

    [methods.linear-q]
    base = "../examples/linear_q.py:LinearQ"
    params = { lr = 0.05, epsilon = 0.2 }
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class LinearQConfig:
    lr: float = 0.1
    """Normalised step size: each update moves Q(s, a) this fraction of the way to its target."""
    gamma: float = 0.95
    epsilon: float = 0.1
    """Share of random (allowed) actions while training."""
    optimism: float = 2.0
    """Every Q-value starts here (the bias weight), above any return a step can earn: actions not yet tried look
    better than tried ones, so it explores. From zero, LAND (reward 0, the episode over) beats every move (-0.2
    each) at once, and the agent learns to land where it starts."""


class LinearQ:
    """Learned example: a linear Q-function over the flattened observation, trained by masked Q-learning."""

    name = "linear-q"
    label = "Linear Q (example)"
    Config = LinearQConfig

    def __init__(self, context):
        self.config = context.config or LinearQConfig()
        self.keys = list(context.observation_space.spaces)
        features = sum(int(np.prod(space.shape)) for space in context.observation_space.spaces.values())
        self.weights = np.zeros((context.num_actions, features + 1))  # + 1: a bias per action
        self.weights[:, -1] = self.config.optimism
        self.rng = np.random.default_rng(context.seed)
        self._batch: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._env_steps = 0
        self._updates = 0

    # --- acting ---------------------------------------------------------------------------------------------------

    def begin_episodes(self, state, envs: np.ndarray) -> None:
        return None

    def act(self, obs: dict[str, np.ndarray], state, explore: bool = False) -> np.ndarray:
        allowed = state.action_masks()
        actions = np.where(allowed, self._q(obs), -np.inf).argmax(axis=1)
        if explore:
            for env in np.flatnonzero(self.rng.random(len(actions)) < self.config.epsilon):
                actions[env] = self.rng.choice(np.flatnonzero(allowed[env]))
        return actions.astype(np.int64)

    def _features(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        n = len(obs[self.keys[0]])
        parts = [np.asarray(obs[key], dtype=np.float64).reshape(n, -1) for key in self.keys]
        return np.hstack([*parts, np.ones((n, 1))])

    def _q(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self._features(obs) @ self.weights.T

    # --- learning -------------------------------------------------------------------------------------------------

    def observe(self, obs, actions, result, next_obs, state) -> None:
        # state is the task after the step: its mask is next_obs's, so the target's max is over allowed actions.
        next_q = np.where(state.action_masks(), self._q(next_obs), -np.inf).max(axis=1)
        # A terminal transition has no future; a truncated one does (the episode was cut, not ended).
        future = np.where(result.terminated, 0.0, next_q)
        target = result.reward + self.config.gamma * future
        self._batch = (self._features(obs), np.asarray(actions, dtype=np.int64), target)
        self._env_steps += len(actions)

    def update(self) -> dict[str, float] | None:
        if self._batch is None:
            return None
        phi, actions, target = self._batch
        self._batch = None
        error = target - np.einsum("nf,nf->n", phi, self.weights[actions])
        # Normalised LMS: a step of lr * error / |phi|^2 does not depend on how many features there are.
        step = self.config.lr * error / np.einsum("nf,nf->n", phi, phi)
        np.add.at(self.weights, actions, step[:, None] * phi)
        self._updates += 1
        return {"td_error": float(np.abs(error).mean())}

    @property
    def env_steps(self) -> int:
        return self._env_steps

    @property
    def gradient_updates(self) -> int:
        return self._updates

    # --- checkpoint: numpy arrays and numbers only (a checkpoint never holds code) ----------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {"weights": self.weights, "env_steps": self._env_steps, "updates": self._updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        weights = np.asarray(state["weights"], dtype=np.float64)
        if weights.shape != self.weights.shape:
            raise ValueError(f"weights of shape {weights.shape}, this task needs {self.weights.shape}")
        self.weights = weights.copy()
        self._env_steps, self._updates = int(state["env_steps"]), int(state["updates"])
