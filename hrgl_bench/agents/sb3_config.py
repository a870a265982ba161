"""The ``sb3`` method's settings (:class:`SB3Config`): plain data, apart from the agent
(:mod:`hrgl_bench.agents.sb3`) so that suites naming the method load and validate without the ``sb3`` extra."""

from __future__ import annotations

from dataclasses import dataclass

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
