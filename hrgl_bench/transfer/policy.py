"""The policies a transfer flies: a job's agent from its checkpoint (or a classical reference), run unchanged in
discrete mode, or flown as routes by the waypoint low level in subgoal mode (:mod:`hrgl_bench.transfer.lowlevel`):
a hierarchical agent's high-level subgoals, any other policy's next k moves."""

from __future__ import annotations

from pathlib import Path

from hrgl_bench.agents.external import method_spec
from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.agents.hierarchy.agent import HierarchicalAgent
from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.experiment.job import load_agent
from hrgl_bench.transfer.lowlevel import RolloutRoutePolicy, SubgoalRoutePolicy
from hrgl_bench.transfer.terms import TransferError


def build_policy(base: str, seed: int, task: TaskConfig, checkpoint: Path | None, mode: str,
                 method: str | None = None, params: dict | None = None):
    """The policy of a job for ``mode``: a learned agent from its checkpoint, a classical reference, or a method
    from outside the package (``run --method``: its class loaded again from its file or module, and built with
    the job's ``params`` when it does not learn); in subgoal mode wrapped to fly routes."""
    policy = _grid_policy(base, seed, task, checkpoint, method, params)
    if mode != "subgoal":
        return policy
    return SubgoalRoutePolicy(policy) if isinstance(policy, HierarchicalAgent) else RolloutRoutePolicy(policy)


def _grid_policy(base: str, seed: int, task: TaskConfig, checkpoint: Path | None, method: str | None,
                 params: dict | None):
    spec = method_spec(base)
    if spec.kind == "external" and not spec.learns:
        return build_agent(base, method_config(base, params or {}, seed), task, seed)
    if not spec.learns:
        return make_reference_policy(base, seed=seed)
    if checkpoint is None:
        raise TransferError(f"method '{method or base}' learns: it needs a checkpoint")
    agent, payload = load_agent(Path(checkpoint), task)
    if payload["base"] != base:
        raise TransferError(f"{checkpoint}: a checkpoint of a {payload['base']} agent "
                            f"('{payload['method']}'), not of {base}")
    return agent


def _agent_of(policy) -> HierarchicalAgent | None:
    inner = policy.agent if isinstance(policy, SubgoalRoutePolicy) else policy
    return inner if isinstance(inner, HierarchicalAgent) else None


def plan_cells(policy, task) -> tuple[tuple[int, int] | None, list[tuple[int, int]]]:
    """The current subgoal cell and landmark cells of a hierarchical policy (none for other policies)."""
    agent = _agent_of(policy)
    if agent is None:
        return None, []
    width = task.map.shape[1]
    subgoal = divmod(int(agent.current_subgoals(task)[0]), width)
    landmarks = [divmod(int(c), width) for c in agent.current_landmarks(task, 0)]
    return subgoal, landmarks
