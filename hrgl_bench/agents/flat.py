"""Flat Double-DQN reference in the style of Theile et al. 2020: local and global maps into one
Q-network over the primitive actions."""

from __future__ import annotations

from typing import Any

import numpy as np

from hrgl_bench.agents.base import GridState
from hrgl_bench.agents.dqn.learner import DoubleDQN, DQNConfig
from hrgl_bench.agents.dqn.networks import ObsSpec, subset
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore, StepResult

FLAT_KEYS = ("local", "global", "battery", "position")


def task_mask(state: GridState) -> np.ndarray | None:
    """(N, A) bool: the task's action mask now (:mod:`hrgl_bench.envs.masks`); None when it masks nothing."""
    if state.config.action_mask == "none":
        return None
    return state.action_masks()


class FlatDQNAgent:
    """One DDQN that sees every map and picks primitive actions directly."""

    name = "flat"
    learns = True

    def __init__(self, obs_spec: ObsSpec, num_actions: int, config: DQNConfig | None = None,
                 device: str = "cpu"):
        self.spec = ObsSpec(tuple(k for k in obs_spec.keys if k.name in FLAT_KEYS))
        self.dqn = DoubleDQN(self.spec, num_actions, config or DQNConfig(), device)

    @classmethod
    def for_task(cls, task: TaskConfig, config: DQNConfig, core: GridCore, device: str = "cpu") -> FlatDQNAgent:
        """The agent for ``task``, its layout read off ``core``'s observation."""
        return cls(ObsSpec.from_space(core.observation_shape.space()), core.num_actions, config, device)

    def learners(self) -> dict[str, DoubleDQN]:
        """Its learner by level name (one level)."""
        return {"dqn": self.dqn}

    def begin_episodes(self, state: GridState, envs: np.ndarray) -> None:
        return None

    def act(self, obs: dict[str, np.ndarray], state: GridState, explore: bool = False) -> np.ndarray:
        return self.dqn.act(subset(obs, self.spec.names), explore, task_mask(state))

    def observe(self, obs: dict[str, np.ndarray], actions: np.ndarray, result: StepResult,
                next_obs: dict[str, np.ndarray], state: GridState) -> None:
        self.dqn.observe(subset(obs, self.spec.names), actions, result.reward, subset(next_obs, self.spec.names),
                         result.terminated, next_mask=task_mask(state))

    def update(self) -> dict[str, float] | None:
        return self.dqn.maybe_update()

    @property
    def env_steps(self) -> int:
        return self.dqn.env_steps

    @property
    def gradient_updates(self) -> int:
        return self.dqn.updates

    def state_dict(self) -> dict[str, Any]:
        return {"dqn": self.dqn.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.dqn.load_state_dict(state["dqn"])
