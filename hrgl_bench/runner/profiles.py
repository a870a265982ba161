"""Run profiles: how much training a suite gets. ``suites/_shared.toml`` sets every profile's budget for the
suites beside it; a suite file overrides what it must (see the shared file's header)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from hrgl_bench.experiment.budget import FINAL_EPISODES, TrainConfig


@dataclass(frozen=True)
class ProfileInfo:
    """What ``hrgl-bench list`` says about a profile."""

    name: str
    """The ``--profile`` value and the ``[profiles.<name>]`` table of the suite files."""
    length: str
    """How long a suite runs at this budget."""
    purpose: str
    """What the profile is for."""


PROFILES: dict[str, ProfileInfo] = {
    "smoke": ProfileInfo("smoke", "seconds", "the tests: every code path runs, the numbers mean nothing"),
    "quick": ProfileInfo("quick", "Urban in under 20 minutes on 2 cores",
                         "the main job: every method, 5 seeds, enough for the learned methods to land and cover"),
    "standard": ProfileInfo("standard", "hours on 2 cores (far less with --workers on a bigger machine)",
                            "5x the quick budget on the 18-24 cell maps, 15x on the 50-64 cell ones, 10 seeds: "
                            "converged on Urban, not on Mahan"),
    "paper": ProfileInfo("paper", "paper scale (hours to days per suite)", "the published-scale run"),
}
DEFAULT_PROFILE = "quick"

# A profile's table sets these TrainConfig fields directly; the runner sets each job's seed.
TRAIN_FIELDS = tuple(f.name for f in fields(TrainConfig) if f.name != "seed")


@dataclass(frozen=True)
class ProfileBudget:
    """One profile's budget in the suite files (``[profiles.<name>]``), applied identically to every method.

    The table's training keys (``total_env_steps``, ``num_envs``, ``eval_every``, ``eval_episodes``,
    ``eval_envs``) are :class:`~hrgl_bench.experiment.budget.TrainConfig`'s fields, with its defaults and
    checks; the other keys are these fields."""

    train: TrainConfig = field(default_factory=TrainConfig)
    """The training budget of each learned job, written as TrainConfig's fields in the profile's table (its
    ``seed`` is the job's, set by the runner)."""
    final_episodes: int = FINAL_EPISODES
    """Episodes of the final evaluation of each job."""
    learner: dict[str, Any] = field(default_factory=dict)
    """Budget-dependent DDQN settings for every learner (e.g. ``learning_starts``), on top of ``[learner]``."""
    hierarchy: dict[str, Any] = field(default_factory=dict)
    """Budget-dependent hierarchy settings (e.g. adjacency schedule), on top of ``[hierarchy]``."""
    seeds: int | None = None
    """How many seeds this profile runs: the suite's list, continued with the next integers (None: the list)."""

    def __post_init__(self) -> None:
        for name, value in {"final_episodes": self.final_episodes,
                            "seeds": 1 if self.seeds is None else self.seeds}.items():
            if value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")


def check_profile(name: str) -> str:
    if name not in PROFILES:
        raise ValueError(f"unknown profile '{name}' (valid: {', '.join(PROFILES)})")
    return name
