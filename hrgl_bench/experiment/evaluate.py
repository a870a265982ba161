"""Run a policy for a number of episodes on a batched core and collect per-episode metrics."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hrgl_bench.agents.base import Policy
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
                 record_trajectories: bool = False) -> EpisodeLog:
    """Play exactly ``episodes`` episodes over the core's N envs (each env plays its share)."""
    log = EpisodeLog()
    width = core.map.shape[1]
    paths: list[list[tuple[int, int]]] = [[] for _ in range(core.num_envs)]
    for event in rollout(policy, core, split_episodes(episodes, core.num_envs), explore=explore):
        if isinstance(event, Began):
            if record_trajectories:
                for i in event.envs:
                    paths[i] = [divmod(int(core.pos[i]), width)]
            continue
        if record_trajectories:
            for i in np.flatnonzero(event.running):
                paths[i].append(divmod(int(core.pos[i]), width))
        if len(event.finished):
            metrics = core.metrics()
            for i in event.finished:
                log.records.append({"env": float(i), **{k: float(v[i]) for k, v in metrics.items()}})
                if record_trajectories:
                    log.trajectories.append(paths[i])
    return log
