"""The one step loop: a policy drives a batched task's N envs in lockstep, and every consumer reads its events.

Training, learning-curve and final evaluation, the low level's pretraining, the transfer evaluation, MCAP logs
and videos all play episodes through :func:`rollout` (the model is Brax's ``training/acting.py``: one unroll
that every trainer and evaluator uses). It is a generator of two events, so that each consumer keeps only what
it does with a step, and the loop itself stays the hot path's few array operations:

- :class:`Began`: episodes started in some envs (reset, and the policy told). The task shows their first state.
- :class:`Stepped`: every running env took one action. The task shows the state after it, with the envs whose
  episode just ended still in their final state (their metrics), until the consumer asks for the next event.

The loop either plays a quota of episodes per env (evaluation: an env idles, its episode ended, once its share
is played) or runs every env forever, restarting each finished episode (training: the consumer stops when its
step budget is spent).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hrgl_bench.agents.base import GridState, Policy
from hrgl_bench.envs.grid.core import StepResult


class SteppedTask(GridState, Protocol):
    """What the loop drives: the grid core and the MuJoCo task both expose it."""

    done: np.ndarray

    def reset(self, envs: np.ndarray | None = None, observe: bool = True) -> dict[str, np.ndarray] | None: ...
    def observe(self) -> dict[str, np.ndarray]: ...
    def step(self, actions, active: np.ndarray | None = None) -> StepResult: ...


@dataclass(frozen=True)
class Began:
    """Episodes began in ``envs``: they were reset and the policy's ``begin_episodes`` was called."""

    envs: np.ndarray


@dataclass(frozen=True)
class Stepped:
    """One lockstep action of the running envs."""

    obs: dict[str, np.ndarray]
    """What the actions were chosen on: a copy with ``copy_obs=True``, else the task's live buffers, which the
    next observation overwrites."""
    actions: np.ndarray
    """The policy's actions, one per env (idle envs' entries were not applied)."""
    result: StepResult
    next_obs: dict[str, np.ndarray]
    """The task's live buffers after the action, before any env restarts (a finished env's last observation)."""
    running: np.ndarray
    """(N,) bool: the envs that took this action."""
    finished: np.ndarray
    """Indices of the envs whose episode ended with this action."""


Event = Began | Stepped


def split_episodes(episodes: int, num_envs: int) -> np.ndarray:
    """Per env, its share of ``episodes``: as even as they come, the first envs playing one more."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    quota = np.full(num_envs, episodes // num_envs, dtype=np.int64)
    quota[: episodes % num_envs] += 1
    return quota


def rollout(policy: Policy, task: SteppedTask, episodes: np.ndarray | None = None, *, explore: bool = False,
            copy_obs: bool = False) -> Iterator[Event]:
    """Play ``policy`` on ``task`` and yield each :class:`Began` and :class:`Stepped` event.

    ``episodes`` gives per env how many episodes it plays (see :func:`split_episodes`); the generator ends when
    all are played. ``None`` runs every env forever, restarting finished episodes, until the consumer stops.
    ``copy_obs`` keeps the observation each action was chosen on (a learner stores it with the next one).
    """
    quota = None if episodes is None else np.array(episodes, dtype=np.int64).reshape(-1)
    if quota is not None and len(quota) != task.num_envs:
        raise ValueError(f"episodes names {len(quota)} envs, the task has {task.num_envs}")
    running = np.ones(task.num_envs, dtype=bool) if quota is None else quota > 0
    obs = task.reset()  # every env starts in a valid state, so a policy may read any env's row
    task.done[~running] = True
    policy.begin_episodes(task, np.flatnonzero(running))
    yield Began(np.flatnonzero(running))
    everyone = bool(running.all())
    while everyone or running.any():
        actions = policy.act(obs, task, explore=explore)
        before = {key: value.copy() for key, value in obs.items()} if copy_obs else obs
        # With every env running, the plain step is the fast path (and equal to the masked one).
        result = task.step(actions) if everyone else task.step(np.where(running, actions, 0), active=running)
        obs = task.observe()
        ended = result.terminated | result.truncated
        finished = np.flatnonzero(ended if everyone else ended & running)
        yield Stepped(before, actions, result, obs, running, finished)
        if not len(finished):
            continue
        again = finished
        if quota is not None:
            quota[finished] -= 1
            again = finished[quota[finished] > 0]
            running = running.copy()  # the mask the consumer was handed stays as it was
            running[finished] = quota[finished] > 0
            everyone = bool(running.all())
        if len(again):
            task.reset(again, observe=False)
            policy.begin_episodes(task, again)
            yield Began(again)
            obs = task.observe()
