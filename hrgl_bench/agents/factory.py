"""A method's config from a plain dict (a suite's TOML table) and its agent for a task.

The method's facts are the registry's (:mod:`hrgl_bench.agents.registry`); its ``kind`` says which config class
and agent class build it (:data:`KINDS`); a reference is the policy of its name; an external method is its own
class, built as :mod:`hrgl_bench.agents.external` says.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hrgl_bench.agents import external
from hrgl_bench.agents.base import Policy
from hrgl_bench.agents.dqn.learner import DQNConfig
from hrgl_bench.agents.external import method_spec
from hrgl_bench.agents.flat import FlatDQNAgent
from hrgl_bench.agents.hierarchy.agent import HierarchicalAgent
from hrgl_bench.agents.hierarchy.config import HierarchyConfig
from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.agents.registry import UnknownMethodError
from hrgl_bench.agents.sb3_config import SB3Config
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.extras import load_extra
from hrgl_bench.typed import ConfigError, dataclass_from_dict


@dataclass(frozen=True)
class LearnedKind:
    """How a learned kind is built: its config class, the config fields the runner sets (never a suite), and
    ``build(task, config, core, device)``."""

    config: type
    runner_fields: tuple[str, ...]
    build: Callable[[TaskConfig, Any, GridCore, str], Policy]


KINDS: dict[str, LearnedKind] = {
    "hierarchical": LearnedKind(HierarchyConfig, ("method", "seed"), HierarchicalAgent.for_task),
    "learned": LearnedKind(DQNConfig, ("seed",), FlatDQNAgent.for_task),
    "sb3": LearnedKind(SB3Config, ("seed",), lambda *args: _sb3_agent().for_task(*args)),
}


def _sb3_agent() -> type:
    """MaskablePPOAgent, whose module imports Stable-Baselines3 (the ``sb3`` extra) at its top."""
    return load_extra("sb3", "hrgl_bench.agents.sb3:MaskablePPOAgent")


def method_config(base: str, params: dict[str, Any], seed: int, prefix: str = "method"):
    """The config object of a method: HierarchyConfig, DQNConfig (flat), SB3Config (sb3), None (references) or an
    external method's own ``Config`` (None without one)."""
    try:
        spec = method_spec(base)
    except UnknownMethodError as exc:
        raise ConfigError(prefix, str(exc)) from None
    if spec.kind == "external":
        return external.external_config(base, params, prefix)
    kind = KINDS.get(spec.kind)
    if kind is None:
        if params:
            raise ConfigError(f"{prefix}.{sorted(params)[0]}", f"the '{base}' reference takes no parameters")
        return None
    owned = {"method": base, "seed": seed}
    owned = {k: owned[k] for k in kind.runner_fields}
    return dataclass_from_dict(kind.config, {**params, **owned}, prefix, base=kind.config(**owned))


def build_agent(base: str, config, task: TaskConfig, seed: int, core: GridCore | None = None,
                device: str = "cpu"):
    """An agent for ``task``: learned agents read their layout off the task's observation. ``device`` is a
    torch device for the learners' networks (``resolve_device`` turns ``auto`` into one)."""
    spec = method_spec(base)
    if spec.kind == "external":
        return external.build_external(base, config, task, seed, core or GridCore(task, 1, seed=seed), device)
    kind = KINDS.get(spec.kind)
    if kind is None:
        return make_reference_policy(base, seed=seed)
    return kind.build(task, config, core or GridCore(task, 1, seed=seed), device)
