"""Run a policy for a number of episodes on a batched core, collect per-episode metrics and summarise them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hrgl_bench.agents.base import Policy
from hrgl_bench.envs.task import milestone_key
from hrgl_bench.rollout import Began, SteppedTask, rollout, split_episodes


@dataclass
class EpisodeLog:
    """Metrics of finished episodes, one list entry per episode, in completion order."""

    records: list[dict[str, float]] = field(default_factory=list)
    trajectories: list[list[tuple[int, int]]] = field(default_factory=list)

    def column(self, key: str) -> np.ndarray:
        return np.array([r[key] for r in self.records], dtype=np.float64)

    def mean(self, key: str) -> float:
        return float(self.column(key).mean()) if self.records else float("nan")


def run_episodes(policy: Policy, core: SteppedTask, episodes: int, *, explore: bool = False,
                 record_trajectories: bool = False, on_finished: Callable[[int], None] | None = None) -> EpisodeLog:
    """Play exactly ``episodes`` episodes over the core's N envs (each env plays its share); ``on_finished`` hears
    the number of episodes finished so far whenever some finish."""
    log = EpisodeLog()
    paths: list[list[tuple[int, int]]] = [[] for _ in range(core.num_envs)]
    for event in rollout(policy, core, split_episodes(episodes, core.num_envs), explore=explore):
        if isinstance(event, Began):
            if record_trajectories:
                for i in event.envs:
                    paths[i] = [core.map.cell_of(int(core.pos[i]))]
            continue
        if record_trajectories:
            for i in np.flatnonzero(event.running):
                paths[i].append(core.map.cell_of(int(core.pos[i])))
        if len(event.finished):
            metrics = core.metrics()
            for i in event.finished:
                log.records.append({"env": float(i), **{k: float(v[i]) for k, v in metrics.items()}})
                if record_trajectories:
                    log.trajectories.append(paths[i])
            if on_finished is not None:
                on_finished(len(log.records))
    return log


def arrival_key(milestone: float) -> str:
    """Summary key of the share of episodes that reached ``milestone`` coverage (beside :func:`milestone_key`)."""
    return f"arrival_{milestone:.2f}"


def steps_to_milestone(steps: np.ndarray, miss_steps: int) -> np.ndarray:
    """Episodes' steps to a milestone (-1: never reached, as the envs report it), a miss counting as
    ``miss_steps`` (the task's :attr:`~hrgl_bench.envs.config.TaskConfig.max_episode_steps`)."""
    steps = np.asarray(steps, dtype=np.float64)
    return np.where(steps >= 0, steps, miss_steps)


def summarise(log: EpisodeLog, milestones: tuple[float, ...], miss_steps: int) -> dict[str, float]:
    """Mean coverage, landing, cral; per milestone the arrival rate and mean steps (see :func:`steps_to_milestone`)."""
    out = {key: log.mean(key) for key in ("coverage", "landed", "crashed", "cral", "steps", "return")}
    for m in milestones:
        steps = log.column(milestone_key(m))
        out[arrival_key(m)] = float((steps >= 0).mean())
        out[milestone_key(m)] = float(steps_to_milestone(steps, miss_steps).mean())
    return out


def read_diagnostics(policy: Policy, core: SteppedTask) -> dict[str, float]:
    """The policy's mechanism diagnostics for the episodes just played on ``core``
    (:meth:`~hrgl_bench.agents.hierarchy.agent.HierarchicalAgent.read_diagnostics`); a policy without them has
    none."""
    read = getattr(policy, "read_diagnostics", None)
    return read(core) if read is not None else {}
