"""The transfer's episodes: a job's policy on a one-env grid core or MuJoCo quadrotor task (a mode and a
robustness variant), one :class:`EvalUnit` at a time, in the runner's worker processes."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, TextIO

import numpy as np

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.quadrotor.config import QuadrotorConfig
from hrgl_bench.envs.quadrotor.disturbances import apply_disturbances, variant
from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask
from hrgl_bench.rollout import Began, rollout, split_episodes
from hrgl_bench.runner.executor import map_in_workers
from hrgl_bench.seeding import EVAL_SEED_BASE
from hrgl_bench.transfer.jobs import TransferJob
from hrgl_bench.transfer.policy import build_policy
from hrgl_bench.transfer.terms import GRID, MODES, MUJOCO, NOMINAL, TransferError


def quadrotor_config(mode: str, render_size: tuple[int, int] | None = None) -> QuadrotorConfig:
    """The quadrotor settings of a transfer mode (defaults otherwise)."""
    if mode not in MODES:
        raise TransferError(f"unknown mode '{mode}' (valid: {', '.join(MODES)})")
    quad = QuadrotorConfig()
    if mode == "subgoal":
        quad = replace(quad, action_mode="route")
    if render_size is not None:
        quad = replace(quad, render_size=render_size)
    return quad


def make_task(env: str, task: TaskConfig, mode: str, variant_name: str, episode_seed: int, *,
              render_size: tuple[int, int] | None = None):
    """The one-env grid core or quadrotor task of an evaluation, seeded, with the variant's disturbances."""
    if env == GRID:
        return GridCore(task, 1, seed=episode_seed)
    chosen = variant(variant_name)
    quad_task = QuadrotorCoverageTask(task, quadrotor_config(mode, render_size), seed=episode_seed,
                                      render=render_size is not None)
    apply_disturbances(quad_task, chosen.disturbances, episode_seed)
    return quad_task


StepCallback = Callable[[Any, Any, int], None]
"""``callback(task, action, step)``: called after reset (action None, step 0) and after every action."""


def play_episodes(policy, task, episodes: int, on_step: StepCallback | None = None) -> list[dict[str, Any]]:
    """Play ``episodes`` greedy episodes of ``policy`` on a one-env task (the grid core or the MuJoCo task, both
    :class:`~hrgl_bench.rollout.SteppedTask`); returns each episode's final metrics.

    The one step loop (:func:`hrgl_bench.rollout.rollout`), plus the step callback.
    """
    if task.num_envs != 1:
        raise ValueError(f"play_episodes drives one env, the task has {task.num_envs}")
    records = []
    step = 0
    for event in rollout(policy, task, split_episodes(episodes, 1)):
        if isinstance(event, Began):
            step = 0
            if on_step is not None:
                on_step(task, None, step)
            continue
        step += 1
        if on_step is not None:
            on_step(task, event.actions, step)
        if len(event.finished):  # the ended episode's final state, until the loop starts the next one
            records.append(dict(task.metrics_of(0)))
    return records


@dataclass(frozen=True)
class EvalUnit:
    """One evaluation: a job's policy on the grid or in MuJoCo (a mode and a variant) for some episodes."""

    job: TransferJob
    env: str
    mode: str
    variant: str
    episodes: int

    @property
    def episode_seed(self) -> int:
        return EVAL_SEED_BASE + self.job.seed

    @property
    def key(self) -> tuple[str, str, int, str, str, str]:
        return (self.job.suite, self.job.method, self.job.seed, self.env, self.mode, self.variant)

    def describe(self) -> str:
        where = GRID if self.env == GRID else f"mujoco/{self.mode}/{self.variant}"
        return f"{self.job.job_id} {where}"


@dataclass(frozen=True)
class UnitResult:
    unit: EvalUnit
    records: list[dict[str, Any]]
    wall_time: float


def evaluate_unit(unit: EvalUnit) -> UnitResult:
    """Play one unit's episodes (in whichever process runs it)."""
    start = time.perf_counter()
    job = unit.job
    policy = build_policy(job.base, job.seed, job.task, job.checkpoint, unit.mode, job.method, job.params)
    task = make_task(unit.env, job.task, unit.mode, unit.variant, unit.episode_seed)
    records = play_episodes(policy, task, unit.episodes)
    return UnitResult(unit, records, time.perf_counter() - start)


def plan_units(suites: Sequence, episodes: int, modes: Sequence[str], variants: Sequence[str]) -> list[EvalUnit]:
    """Grid and nominal MuJoCo units of every job and mode, then the robustness variants in the first mode."""
    units = []
    for suite in suites:
        for job in suite.jobs:
            job_modes = list(modes)
            units.append(EvalUnit(job, GRID, "discrete", NOMINAL, episodes))
            units.extend(EvalUnit(job, MUJOCO, mode, NOMINAL, episodes) for mode in job_modes)
            units.extend(EvalUnit(job, MUJOCO, job_modes[0], v, episodes) for v in variants if v != NOMINAL)
    return units


def evaluate_units(units: Sequence[EvalUnit], workers: int, err: TextIO) -> list[UnitResult]:
    """Every unit's episodes (in ``workers`` processes), in the units' order, with a progress line each."""
    finished = []

    def progress(result: UnitResult) -> None:
        finished.append(result)
        coverage = np.mean([r["coverage"] for r in result.records])
        print(f"  [{len(finished)}/{len(units)}] {result.unit.describe()}: coverage {coverage:.1%} "
              f"({result.wall_time:.1f} s)", file=err, flush=True)

    # MuJoCo units first: they are the long ones, so the pool ends on short grid units. The runner's local pool:
    # spawned workers (no forked torch threads or GL state; each makes its own renderer), one torch thread each.
    order = sorted(range(len(units)), key=lambda i: units[i].env == GRID)
    done = map_in_workers(evaluate_unit, [units[i] for i in order], workers, progress)
    return [result for _, result in sorted(zip(order, done, strict=True), key=lambda pair: pair[0])]
