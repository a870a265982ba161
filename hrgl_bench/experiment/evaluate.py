"""Run a policy for a number of episodes on a batched core and collect per-episode metrics."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hrgl_bench.agents.base import Policy
from hrgl_bench.envs.grid.core import GridCore


@dataclass
class EpisodeLog:
    """Metrics of finished episodes, one list entry per episode, in completion order."""

    records: list[dict[str, float]] = field(default_factory=list)
    trajectories: list[list[tuple[int, int]]] = field(default_factory=list)

    def column(self, key: str) -> np.ndarray:
        return np.array([r[key] for r in self.records], dtype=np.float64)

    def mean(self, key: str) -> float:
        return float(self.column(key).mean()) if self.records else float("nan")


def run_episodes(policy: Policy, core: GridCore, episodes: int, *, explore: bool = False,
                 record_trajectories: bool = False) -> EpisodeLog:
    """Play exactly ``episodes`` episodes over the core's N envs (each env plays its share)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    log = EpisodeLog()
    width = core.map.shape[1]
    quota = np.full(core.num_envs, episodes // core.num_envs)
    quota[: episodes % core.num_envs] += 1
    running = quota > 0
    obs = core.reset()
    core.done[~running] = True
    policy.begin_episodes(core, np.flatnonzero(running))
    paths = [[divmod(int(p), width)] for p in core.pos] if record_trajectories else None
    while running.any():
        actions = policy.act(obs, core, explore=explore)
        result = core.step(np.where(running, actions, 0), active=running)
        if paths is not None:
            for i in np.flatnonzero(running):
                paths[i].append(divmod(int(core.pos[i]), width))
        finished = np.flatnonzero((result.terminated | result.truncated) & running)
        if len(finished):
            metrics = core.metrics()
            for i in finished:
                log.records.append({"env": float(i), **{k: float(v[i]) for k, v in metrics.items()}})
                if paths is not None:
                    log.trajectories.append(paths[i])
            quota[finished] -= 1
            again = finished[quota[finished] > 0]
            running[finished] = quota[finished] > 0
            if len(again):
                core.reset(again, observe=False)
                policy.begin_episodes(core, again)
                if paths is not None:
                    for i in again:
                        paths[i] = [divmod(int(core.pos[i]), width)]
        obs = core.observe()
    return log
