"""The ``sb3`` method: sb3-contrib's MaskablePPO, trained through the SB3 adapter
(:class:`~hrgl_bench.integrations.sb3.GridCoverageSB3VecEnv`) on exactly the suite's task, masks included.

A row a reader already trusts beside the benchmark's own learners: SB3's implementation, one configuration
(:class:`SB3Config`, the same for every suite; a suite changes it only in ``[methods.sb3.params]``), the
profile's budget of env steps like every learned method. It trains in SB3's own loop
(:func:`hrgl_bench.experiment.train.train_sb3`), not in the benchmark's, and acts like any policy otherwise:
greedy (the most probable allowed action) when evaluated, sampled when exploring.

Stable-Baselines3 and sb3-contrib are the optional ``sb3`` extra: they are imported when an agent is built, so a
suite naming the method loads without them and its jobs fail in one line saying which extra to install.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrgl_bench.agents.base import GridState
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.typed import check_fields


@dataclass(frozen=True)
class SB3Config:
    """MaskablePPO's settings (its own names and meanings). The defaults are the one documented configuration,
    the same for every suite: SB3's PPO defaults except three.

    * ``gamma = 0.95``, the discount of every other learner of the suites (their ``[learner]``), not SB3's 0.99.
      Measured on Urban at the quick budget (10,000 env steps, 8 envs, seeds 1-3, 50 greedy episodes each): with
      0.99 the greedy policy landed on its start pad at once in most seeds (coverage 0%, 0%, 24% with 128-step
      rollouts and batches of 64; 0% in 2 of 3 seeds with 16 envs), with 0.95 it covered 65%, 68% and 74%. A
      landing ends the episode at reward 0 while each step costs 0.2, and under a long horizon the untrained
      policy's wandering flights are worth less than landing, so it learns to land before it learns to cover.
    * ``n_steps = 64``: rollouts of ``64 * num_envs`` transitions, so 10,000 env steps give 19 policy updates.
    * ``ent_coef = 0.05``: an entropy bonus (SB3's default is none) keeps it exploring past that trap."""

    seed: int = 0
    """The job's seed (set by the runner)."""
    n_steps: int = 64
    """Steps per env per rollout (one rollout is ``n_steps * num_envs`` transitions)."""
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.95
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.05
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    hidden_sizes: tuple[int, ...] = (64, 64)
    """The policy's and the value function's hidden layers (SB3's ``net_arch``), over SB3's flattened inputs."""

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("n_steps", "batch_size", "n_epochs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.batch_size < 2:
            raise ValueError(f"batch_size must be >= 2 (PPO normalises advantages per batch), got {self.batch_size}")
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise ValueError(f"hidden_sizes must be one or more positive sizes, got {list(self.hidden_sizes)}")
        for name in ("learning_rate", "clip_range"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("gamma", "gae_lambda"):
            if not 0 < getattr(self, name) <= 1:
                raise ValueError(f"{name} must lie in (0, 1], got {getattr(self, name)}")
        for name in ("ent_coef", "vf_coef", "max_grad_norm"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


def _sb3():
    """sb3-contrib's MaskablePPO and SB3's seeding, or a one-line error naming the extra."""
    try:
        from sb3_contrib import MaskablePPO
        from stable_baselines3.common.utils import set_random_seed
    except ImportError as exc:
        raise ImportError(f"the 'sb3' method needs Stable-Baselines3 and sb3-contrib: pip install 'hrgl-bench[sb3]' "
                          f"({exc})") from None
    return MaskablePPO, set_random_seed


class MaskablePPOAgent:
    """MaskablePPO as a benchmark policy: ``act`` asks its policy for the allowed actions' choice (the task's
    masks); :meth:`attach` gives it the env it trains on (the experiment layer's loop calls SB3's ``learn``)."""

    name = "sb3"
    learns = True

    def __init__(self, task: TaskConfig, config: SB3Config, device: str = "cpu", gmap: GridMap | None = None):
        from hrgl_bench.integrations.sb3 import GridCoverageSB3VecEnv

        self.task, self.config, self.device = task, config, device
        # A one-env adapter of the task only gives the model its spaces; attach() replaces it to train.
        self.model = self._new_model(GridCoverageSB3VecEnv(1, task, seed=0, gmap=gmap))
        self._minibatches = self._minibatches_per_epoch(1)

    @classmethod
    def for_task(cls, task: TaskConfig, config: SB3Config, core, device: str = "cpu") -> MaskablePPOAgent:
        """The runner's builder (:data:`hrgl_bench.agents.factory.KINDS`): the task (on ``core``'s map) fixes the
        spaces."""
        return cls(task, config, device, gmap=core.map)

    def _new_model(self, env):
        maskable_ppo, set_random_seed = _sb3()
        c = self.config
        # SB3 seeds its env with seed + i when given a seed, which would overlap the envs of neighbouring seeds:
        # the env keeps the runner's stream, and the generators SB3 draws from (torch, numpy's global one for
        # its minibatches, random) are seeded here instead.
        set_random_seed(c.seed)
        return maskable_ppo("MultiInputPolicy", env, n_steps=c.n_steps, batch_size=c.batch_size,
                            n_epochs=c.n_epochs, learning_rate=c.learning_rate, gamma=c.gamma,
                            gae_lambda=c.gae_lambda, clip_range=c.clip_range, ent_coef=c.ent_coef, vf_coef=c.vf_coef,
                            max_grad_norm=c.max_grad_norm, policy_kwargs={"net_arch": list(c.hidden_sizes)},
                            seed=None, device=self.device, verbose=0)

    def attach(self, env) -> Any:
        """A fresh model on ``env`` (an untrained agent: training starts from scratch), returned for ``learn``."""
        if self.env_steps:
            raise RuntimeError("attach() starts training from scratch; this agent has trained already")
        self.model = self._new_model(env)
        self._minibatches = self._minibatches_per_epoch(env.num_envs)
        return self.model

    def _minibatches_per_epoch(self, num_envs: int) -> int:
        return math.ceil(self.config.n_steps * num_envs / self.config.batch_size)

    def learners(self) -> dict[str, Any]:
        """No Double-DQN learner (:class:`~hrgl_bench.agents.base.LearningAgent`): SB3 holds the networks."""
        return {}

    def begin_episodes(self, state: GridState, envs: np.ndarray) -> None:
        return None

    def act(self, obs: dict[str, np.ndarray], state: GridState, explore: bool = False) -> np.ndarray:
        # Only the keys it was built for: SB3 looks every key up in its space, and the MuJoCo task adds `vehicle`.
        seen = {key: obs[key] for key in self.model.observation_space.spaces}
        actions, _ = self.model.predict(seen, deterministic=not explore, action_masks=state.action_masks())
        return np.asarray(actions, dtype=np.int64).reshape(state.num_envs)

    @property
    def env_steps(self) -> int:
        return int(self.model.num_timesteps)

    @property
    def gradient_updates(self) -> int:
        """Minibatch steps taken: SB3 counts epochs (``_n_updates``); each epoch is a pass over the rollout."""
        return int(self.model._n_updates) * self._minibatches

    def state_dict(self) -> dict[str, Any]:
        """The policy's and its optimiser's tensors and the counters (no pickle: the checkpoint format's rule)."""
        model = self.model
        return {"policy": model.policy.state_dict(), "optimizer": model.policy.optimizer.state_dict(),
                "env_steps": self.env_steps, "epochs": int(model._n_updates),
                "minibatches_per_epoch": self._minibatches}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        model = self.model
        model.policy.load_state_dict(state["policy"])
        model.policy.optimizer.load_state_dict(state["optimizer"])
        model.num_timesteps = int(state["env_steps"])
        model._n_updates = int(state["epochs"])
        self._minibatches = int(state["minibatches_per_epoch"])  # the training env's count, not this model's
