"""A job's budget: how long and how wide it trains (:class:`TrainConfig`) and how many final episodes score it.

Its own module, importing nothing costly: the run profiles read it (``runner/profiles.py``), and ``hrgl-bench run
--help`` lists the profiles without loading torch.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

FINAL_EPISODES = 50
"""Episodes of a job's final evaluation where its profile gives no ``final_episodes``."""


@dataclass(frozen=True)
class TrainConfig:
    """How long and how wide one training job runs, and how often it is evaluated."""

    total_env_steps: int = 20_000
    """Environment transitions over all N envs."""
    num_envs: int = 8
    """Environments stepped in lockstep."""
    eval_every: int = 2_000
    """Env steps between learning-curve evaluations."""
    eval_episodes: int = 10
    """Greedy episodes per learning-curve point."""
    eval_envs: int = 10
    """Envs of the evaluation core."""
    seed: int = 0
    """The job's seed: its training envs and learning-curve episodes draw from this seed's streams."""

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name != "seed" and getattr(self, f.name) < 1:
                raise ValueError(f"{f.name} must be >= 1, got {getattr(self, f.name)}")
