"""Run profiles: how much training a suite gets. Each suite file sets its own budget for every profile."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hrgl_bench.experiment.train import TrainConfig


@dataclass(frozen=True)
class ProfileInfo:
    name: str
    length: str
    purpose: str


PROFILES: dict[str, ProfileInfo] = {
    "smoke": ProfileInfo("smoke", "seconds", "the tests: every code path runs, the numbers mean nothing"),
    "quick": ProfileInfo("quick", "Urban in under 20 minutes on 2 cores",
                         "the main job: every method, 5 seeds, enough for the learned methods to land and cover"),
    "standard": ProfileInfo("standard", "hours on 2 cores (far less with --workers on a bigger machine)",
                            "a budget at which the methods have converged on Urban and Mahan"),
    "paper": ProfileInfo("paper", "paper scale (hours to days per suite)", "the published-scale run"),
}
DEFAULT_PROFILE = "quick"


@dataclass(frozen=True)
class ProfileBudget:
    """One profile's budget in a suite file (``[profiles.<name>]``), applied identically to every method."""

    total_env_steps: int
    """Environment transitions of each learned job (all of its lockstep envs together)."""
    eval_every: int
    """Env steps between learning-curve points."""
    num_envs: int = 8
    """Training envs stepped in lockstep."""
    eval_episodes: int = 10
    """Greedy episodes per learning-curve point."""
    eval_envs: int = 10
    """Envs of the learning-curve evaluation core."""
    final_episodes: int = 50
    """Episodes of the final evaluation of each job."""
    learner: dict[str, Any] = field(default_factory=dict)
    """Budget-dependent DDQN settings for every learner (e.g. ``learning_starts``), on top of ``[learner]``."""
    hierarchy: dict[str, Any] = field(default_factory=dict)
    """Budget-dependent hierarchy settings (e.g. adjacency schedule), on top of ``[hierarchy]``."""
    seeds: int | None = None
    """How many seeds this profile runs: the suite's list, continued with the next integers (None: the list)."""

    def __post_init__(self) -> None:
        positive = {"total_env_steps": self.total_env_steps, "eval_every": self.eval_every,
                    "num_envs": self.num_envs, "eval_episodes": self.eval_episodes, "eval_envs": self.eval_envs,
                    "final_episodes": self.final_episodes, "seeds": 1 if self.seeds is None else self.seeds}
        for name, value in positive.items():
            if value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")

    def train_config(self) -> TrainConfig:
        return TrainConfig(total_env_steps=self.total_env_steps, num_envs=self.num_envs,
                           eval_every=self.eval_every, eval_episodes=self.eval_episodes, eval_envs=self.eval_envs)


def check_profile(name: str) -> str:
    if name not in PROFILES:
        raise ValueError(f"unknown profile '{name}' (valid: {', '.join(PROFILES)})")
    return name
