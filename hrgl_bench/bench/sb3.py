"""The SB3 adapter's throughput against the batched core's: ``hrgl-bench bench sb3``.

Both step the same task with the same pool of random actions (uniform over the action space, so every one is
valid) at the same N. The core runs as :func:`hrgl_bench.bench.env.batched_rate` does (restart finished envs, step,
build every observation into its buffers); the adapter does what SB3 gets from it (a same-step restart, the
finished envs' last observations and infos, observation arrays no one else holds). Beside them, the core with a
same-step restart: how much of the gap SB3's contract costs the core itself. The three alternate in short rounds
within one run, so a shared machine's load falls on all alike; the ratio is the figure to compare.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hrgl_bench.bench.timing import timed_loop
from hrgl_bench.envs.config import grid_task_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.integrations.sb3 import GridCoverageSB3VecEnv

ACTION_POOL = 64
"""Rows of random actions the steppers cycle through (drawn once, so drawing costs neither side anything)."""


@dataclass(frozen=True)
class AdapterRate:
    map_name: str
    num_envs: int
    core_steps_per_s: float
    same_step_steps_per_s: float
    """The core with a same-step restart (:meth:`GridCore.step_autoreset`): what SB3's contract costs the core
    itself (the finished rows' last views kept, the new episodes' first views written), before any adapter."""
    adapter_steps_per_s: float

    @property
    def ratio(self) -> float:
        return self.adapter_steps_per_s / self.core_steps_per_s


def _action_pool(num_actions: int, num_envs: int) -> np.ndarray:
    return np.random.default_rng(0).integers(0, num_actions, size=(ACTION_POOL, num_envs))


def _core_and_actions(map_name: str, num_envs: int) -> tuple[GridCore, Callable[[], np.ndarray]]:
    """A reset core of the map's registered task, and the next row of the shared random-action pool per call."""
    core = GridCore(grid_task_for_map(map_name), num_envs, seed=0)
    core.reset()
    rows = itertools.cycle(_action_pool(core.num_actions, num_envs))
    return core, lambda: next(rows)


def core_stepper(map_name: str, num_envs: int) -> Callable[[], int]:
    """One step of the batched core as ``bench env`` times it; returns the env-steps it did."""
    core, actions = _core_and_actions(map_name, num_envs)

    def step() -> int:
        if core.done.any():
            core.reset(np.flatnonzero(core.done), observe=False)
        core.step(actions())
        core.observe()
        return num_envs

    return step


def same_step_stepper(map_name: str, num_envs: int) -> Callable[[], int]:
    """One same-step-autoreset step of the core, building into its own buffers."""
    core, actions = _core_and_actions(map_name, num_envs)

    def step() -> int:
        core.step_autoreset(actions())
        return num_envs

    return step


def adapter_stepper(map_name: str, num_envs: int) -> Callable[[], int]:
    """One ``step`` of the SB3 adapter on the same task, as an SB3 algorithm calls it."""
    env = GridCoverageSB3VecEnv(num_envs, grid_task_for_map(map_name), seed=0)
    env.reset()
    rows = itertools.cycle(_action_pool(env.action_space.n, num_envs))

    def step() -> int:
        env.step(next(rows))
        return num_envs

    return step


def adapter_rate(map_name: str, num_envs: int, seconds: float, rounds: int = 6) -> AdapterRate:
    """The three rates over ``rounds`` alternating rounds of ``seconds / (3 * rounds)`` each."""
    steppers = {"core": core_stepper(map_name, num_envs), "same_step": same_step_stepper(map_name, num_envs),
                "adapter": adapter_stepper(map_name, num_envs)}
    done = dict.fromkeys(steppers, 0)
    elapsed = dict.fromkeys(steppers, 0.0)
    for _ in range(rounds):
        for name, step in steppers.items():
            units, spent = timed_loop(step, seconds / (len(steppers) * rounds))
            done[name] += units
            elapsed[name] += spent
    rate = {name: done[name] / elapsed[name] for name in steppers}
    return AdapterRate(map_name, num_envs, rate["core"], rate["same_step"], rate["adapter"])


def run_adapter_benchmark(maps: tuple[str, ...] = ("urban",), sizes: tuple[int, ...] = (64, 1024),
                          seconds: float = 6.0) -> list[AdapterRate]:
    return [adapter_rate(name, n, seconds) for name in maps for n in sizes]


def format_adapter_rates(rates: list[AdapterRate]) -> str:
    lines = ["| map | N | batched core env-steps/s | core, same-step restart | SB3 adapter | adapter / core |",
             "|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {r.map_name} | {r.num_envs} | {r.core_steps_per_s:,.0f} | {r.same_step_steps_per_s:,.0f} "
              f"({r.same_step_steps_per_s / r.core_steps_per_s:.2f}) | {r.adapter_steps_per_s:,.0f} | {r.ratio:.2f} |"
              for r in rates]
    return "\n".join(lines)
