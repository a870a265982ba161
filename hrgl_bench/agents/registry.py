"""Names of the policies the runner and the command line can build."""

from __future__ import annotations

from hrgl_bench.agents.base import Policy, RandomPolicy

REFERENCE_POLICIES = ("greedy", "boustrophedon", "random")


def make_reference_policy(name: str, seed: int = 0) -> Policy:
    """A policy that needs no training: a classical planner or the random floor."""
    key = name.lower()
    if key == "random":
        return RandomPolicy(seed)
    if key == "greedy":
        from hrgl_bench.agents.planners import GreedyFrontierPlanner

        return GreedyFrontierPlanner()
    if key == "boustrophedon":
        from hrgl_bench.agents.planners import BoustrophedonPlanner

        return BoustrophedonPlanner()
    raise ValueError(f"unknown reference policy '{name}' (valid: {', '.join(REFERENCE_POLICIES)})")
