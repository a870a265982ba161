"""The ``sb3`` method: sb3-contrib's MaskablePPO, trained through the SB3 adapter
(:class:`~hrgl_bench.integrations.sb3.GridCoverageSB3VecEnv`) on exactly the suite's task, masks included.

A row a reader already trusts beside the benchmark's own learners: SB3's implementation, one configuration
(:class:`SB3Config`, the same for every suite; a suite changes it only in ``[methods.sb3.params]``), the
profile's budget of env steps like every learned method. It trains in SB3's own loop
(:func:`hrgl_bench.experiment.train.train_sb3`), not in the benchmark's, and acts like any policy otherwise:
greedy (the most probable allowed action) when evaluated, sampled when exploring.

Stable-Baselines3 and sb3-contrib are the optional ``sb3`` extra, imported at this module's top: the factory loads
the module only when it builds the agent (:func:`hrgl_bench.extras.load_extra`), so a suite naming the method
loads without them (its config is :mod:`hrgl_bench.agents.sb3_config`'s) and its jobs fail in one line saying
which extra to install.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from sb3_contrib import MaskablePPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv

from hrgl_bench.agents.base import GridState
from hrgl_bench.agents.sb3_config import SB3Config
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.integrations.sb3 import GridCoverageSB3VecEnv
from hrgl_bench.maps.gridmap import GridMap


class MaskablePPOAgent:
    """MaskablePPO as a benchmark policy: ``act`` asks its policy for the allowed actions' choice (the task's
    masks); :meth:`attach` gives it the env it trains on (the experiment layer's loop calls SB3's ``learn``)."""

    name = "sb3"
    learns = True

    def __init__(self, task: TaskConfig, config: SB3Config, device: str = "cpu", gmap: GridMap | None = None):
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
        c = self.config
        # SB3 seeds its env with seed + i when given a seed, which would overlap the envs of neighbouring seeds:
        # the env keeps the runner's stream, and the generators SB3 draws from (torch, numpy's global one for
        # its minibatches, random) are seeded here instead.
        set_random_seed(c.seed)
        return MaskablePPO("MultiInputPolicy", env, n_steps=c.n_steps, batch_size=c.batch_size,
                            n_epochs=c.n_epochs, learning_rate=c.learning_rate, gamma=c.gamma,
                            gae_lambda=c.gae_lambda, clip_range=c.clip_range, ent_coef=c.ent_coef, vf_coef=c.vf_coef,
                            max_grad_norm=c.max_grad_norm, policy_kwargs={"net_arch": list(c.hidden_sizes)},
                            seed=None, device=self.device, verbose=0)

    @staticmethod
    def training_env(num_envs: int, task: TaskConfig, seed: int, gmap: GridMap | None = None) -> VecEnv:
        """The SB3 adapter of ``task`` that :meth:`attach` and :meth:`learn` train on."""
        return GridCoverageSB3VecEnv(num_envs, task, seed=seed, gmap=gmap)

    def learn(self, total_env_steps: int, after_step: Callable[[int, np.ndarray], bool]) -> None:
        """SB3's ``learn`` on the attached env; ``after_step(env_steps, dones)`` is called after every vector step
        and stops it by returning False."""
        self.model.learn(total_timesteps=total_env_steps, callback=_AfterStep(after_step))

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


class _AfterStep(BaseCallback):
    """Hands every vector step of SB3's loop to a function of (env steps so far, dones)."""

    def __init__(self, after_step: Callable[[int, np.ndarray], bool]):
        super().__init__()
        self.after_step = after_step

    def _on_step(self) -> bool:
        return self.after_step(int(self.num_timesteps), self.locals["dones"])
