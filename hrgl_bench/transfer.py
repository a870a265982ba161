"""Grid-to-continuous transfer: the grid-trained agents of a run flown by the MuJoCo quadrotor, with robustness
variants, per-suite tables, and rollout videos and MCAP logs of one agent.

Protocol
--------
Every complete job of a suite in a run directory (``OUT/<suite>/<method>/seed<S>/``) is evaluated on its own
evaluation task (``eval_task``, else ``task``, from its ``config.json``):

* **grid**: ``episodes`` greedy episodes on a one-env :class:`~hrgl_bench.envs.grid.core.GridCore`;
* **MuJoCo**: the same episodes (same seed, so the same starts, batteries and targets: the quadrotor task draws
  exactly as the grid core's env 0) on a :class:`~hrgl_bench.envs.quadrotor.env.QuadrotorCoverageTask` on the same
  TaskConfig, in one or both modes:

  - ``discrete``: the agent runs unchanged; its discrete actions become the waypoints the controller flies (the
    env's discrete action mode);
  - ``subgoal`` (hierarchical agents only): the high level picks grid subgoals as on the grid, and the vehicle flies
    each subgoal directly (the low level is bypassed), see :class:`SubgoalWaypointPolicy`.

  Learned agents are rebuilt from ``checkpoint.pt``; classical references (which have none) are built directly and
  flown too, as references.

Episodes of job seed ``S`` use seed ``EVAL_SEED_BASE + S``, the runner's final-evaluation seed. Per job the episode
metrics are averaged; the tables give, per method, the mean over seeds with a 95% stratified-bootstrap confidence
interval (:func:`hrgl_bench.analysis.stats.bootstrap_interval`). The transfer gap is paired: per seed, MuJoCo coverage
minus grid coverage of the same episodes, in percentage points.

Robustness: the MuJoCo evaluation is repeated under each variant of
:data:`~hrgl_bench.envs.quadrotor.disturbances.VARIANTS` (wind gusts, mass +20%, thrust -15%, position noise), in
the first chosen mode, and the table gives each variant's coverage and its paired change from the nominal flight.

What can differ in discrete mode: each grid move is flown to the next cell's centre and the camera's footprint
matches the grid's, so undisturbed flights visit the grid's cells and see the grid's targets. The battery is
counted in grid action units from the flown energy (a hover costs about 0.92 of a move, a landing 0.7), so a
policy that watches its battery may act differently, and a move that times out (gusts, model errors) costs more.

Output: Markdown printed, and under ``OUT/transfer/``: ``<suite>_transfer.{md,csv}``, ``<suite>_robustness.{md,csv}``,
``episodes.csv`` (every episode) and ``transfer.json`` (everything, with the settings); videos in ``OUT/videos/``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as futures
import csv
import io
import math
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hrgl_bench.agents.registry import HIERARCHICAL, LEARNED
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.seeding import EVAL_SEED_BASE

DEFAULT_EPISODES = 10
MODES = ("discrete", "subgoal")
GRID = "grid"
MUJOCO = "mujoco"
NOMINAL = "nominal"
SUBGOAL_REACH_CELLS = 1.0
"""Subgoal mode's horizontal reach per waypoint action, cells: one grid move, so steps and the battery's action
units compare with the grid's."""
GAP_GOAL_PP = 2.0
"""The issue's goal: the discrete-mode transfer gap of the hierarchical methods within this many points."""
TRANSFER_DIR = "transfer"
VIDEO_DIR = "videos"

EXIT_OK, EXIT_USAGE, EXIT_OUTPUT = 0, 2, 3


class TransferError(ValueError):
    """Bad input to the transfer or render commands (unknown suite or method, missing or unfitting checkpoint)."""


# ---------------------------------------------------------------------------------------------------------------
# Subgoal mode: the high level's subgoals flown directly as waypoints
# ---------------------------------------------------------------------------------------------------------------


def waypoint_action(task, cell: int, *, land: bool = False) -> np.ndarray:
    """The ``waypoint`` action (1, 3) that flies ``task``'s vehicle toward the centre of flat ``cell`` by at most
    the env's reach, at the nominal altitude; with ``land`` it also descends to the ground (the env ends the
    episode at touchdown: landed on a landing cell, a crash elsewhere).

    Offsets are taken from the navigation estimate (:meth:`QuadrotorCoverageTask.estimated_position`), as the env
    applies them.
    """
    quad = task.quad
    reach = quad.waypoint_reach * float(task.map.cell_size)
    row, col = divmod(int(cell), task.map.shape[1])
    cx, cy = task.frame.cell_to_xy(row, col)
    x, y, z = task.estimated_position().tolist()
    dx, dy = cx - x, cy - y
    distance = math.hypot(dx, dy)
    # Keep the direction and bound the length by the reach: a long leg is flown as several reach-long actions.
    scale = 1.0 if distance <= reach else reach / distance
    ax, ay = dx * scale / reach, dy * scale / reach
    # A full -1 aims a climb-length below the vehicle, which the env clamps to the ground.
    az = -1.0 if land else min(max((quad.altitude - z) / quad.climb, -1.0), 1.0)
    return np.array([[ax, ay, az]], dtype=np.float64)


class SubgoalWaypointPolicy:
    """A :class:`~hrgl_bench.agents.hierarchy.agent.HierarchicalAgent` whose subgoals are flown directly as waypoints.

    The high level decides as on the grid: at the first action, when the vehicle's cell is the subgoal, or after
    ``horizon`` actions (default the agent's k); "return and land" is a commitment, as on the grid. Each action
    flies toward the subgoal cell's centre by at most the env's ``waypoint_reach`` (straight, at the nominal
    altitude: there is no low level to steer around buildings, so a straight leg through one is a collision);
    under "return and land" it flies to the landing cell and, once in it, descends to land.

    Landing: ``waypoint`` mode has no LAND action. A waypoint's height is clamped to ``[0, ceiling]``, and a target
    at height 0 descends until touchdown, which ends the episode as a landing on a landing cell (no faster than
    ``landing_speed``; the position loop slows the descent near its target, so it touches down at a fraction of a
    metre per second) and as a ground-contact crash anywhere else. Unlike the discrete LAND, the camera stays on
    during the descent; its footprint only shrinks, so it sees nothing new.

    Drives a one-env :class:`~hrgl_bench.envs.quadrotor.env.QuadrotorCoverageTask` in ``waypoint`` mode.
    """

    def __init__(self, agent, horizon: int | None = None):
        from hrgl_bench.agents.hierarchy.agent import HierarchicalAgent

        if not isinstance(agent, HierarchicalAgent):
            raise TransferError(f"subgoal mode needs a hierarchical agent (hrl, achmp, hrgl), got "
                                f"{type(agent).__name__}")
        self.agent = agent
        self.name = f"{agent.name}-subgoal"
        self.horizon = int(horizon if horizon is not None else agent.config.subgoal_horizon)
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        self._since_decision = 0

    def begin_episodes(self, state, envs: np.ndarray) -> None:
        self.agent.begin_episodes(state, envs)
        self._since_decision = 0

    def act(self, obs: dict[str, np.ndarray], state, explore: bool = False) -> np.ndarray:
        _require_waypoint_task(state)
        # The agent's per-task option state: evaluation never calls its observe(), which is where it would ask for
        # a new decision, so this wrapper asks (the agent then decides in act(), exactly as on the grid).
        context = self.agent.option_state(state)
        pos = int(state.pos[0])
        if not context.returning[0] and (pos == int(context.subgoal[0]) or self._since_decision >= self.horizon):
            context.needs_decision[0] = True
        if context.needs_decision[0]:
            self._since_decision = 0
        self.agent.act(obs, state, explore=explore, expire_options=False)  # its low-level action is not used
        self._since_decision += 1
        subgoal = int(context.subgoal[0])
        return waypoint_action(state, subgoal, land=bool(context.returning[0]) and pos == subgoal)


def _require_waypoint_task(state) -> None:
    from hrgl_bench.envs.quadrotor.env import ActionMode

    if getattr(state, "mode", None) is not ActionMode.WAYPOINT or state.num_envs != 1:
        raise TransferError("subgoal mode flies waypoints: it drives a one-env QuadrotorCoverageTask with "
                            "action_mode='waypoint'")


# ---------------------------------------------------------------------------------------------------------------
# Policies, tasks and episodes
# ---------------------------------------------------------------------------------------------------------------


def quadrotor_config(mode: str, render_size: tuple[int, int] | None = None):
    """The quadrotor settings of a transfer mode (defaults otherwise)."""
    from hrgl_bench.envs.quadrotor.env import QuadrotorConfig

    if mode not in MODES:
        raise TransferError(f"unknown mode '{mode}' (valid: {', '.join(MODES)})")
    quad = QuadrotorConfig()
    if mode == "subgoal":
        quad = replace(quad, action_mode="waypoint", waypoint_reach=SUBGOAL_REACH_CELLS)
    if render_size is not None:
        quad = replace(quad, render_size=render_size)
    return quad


def build_policy(base: str, seed: int, task: TaskConfig, checkpoint: Path | None, mode: str,
                 method: str | None = None):
    """The policy of a job for ``mode``: a learned agent from its checkpoint, or a classical reference."""
    from hrgl_bench.agents.planners import make_reference_policy
    from hrgl_bench.experiment.job import load_agent

    if mode == "subgoal" and base not in HIERARCHICAL:
        raise TransferError(f"subgoal mode needs a hierarchical method ({', '.join(HIERARCHICAL)}); "
                            f"'{method or base}' is {base}")
    if base not in LEARNED:
        return make_reference_policy(base, seed=seed)
    if checkpoint is None:
        raise TransferError(f"method '{method or base}' learns: it needs a checkpoint")
    agent, payload = load_agent(Path(checkpoint), task)
    if payload["base"] != base:
        raise TransferError(f"{checkpoint}: a checkpoint of a {payload['base']} agent "
                            f"('{payload['method']}'), not of {base}")
    return SubgoalWaypointPolicy(agent) if mode == "subgoal" else agent


def make_task(env: str, task: TaskConfig, mode: str, variant_name: str, episode_seed: int, *,
              render_size: tuple[int, int] | None = None):
    """The one-env grid core or quadrotor task of an evaluation, seeded, with the variant's disturbances."""
    if env == GRID:
        from hrgl_bench.envs.grid.core import GridCore

        return GridCore(task, 1, seed=episode_seed)
    from hrgl_bench.envs.quadrotor.disturbances import apply_disturbances, variant
    from hrgl_bench.envs.quadrotor.env import QuadrotorCoverageTask

    chosen = variant(variant_name)
    quad_task = QuadrotorCoverageTask(task, quadrotor_config(mode, render_size), seed=episode_seed,
                                      render=render_size is not None)
    apply_disturbances(quad_task, chosen.disturbances, episode_seed)
    return quad_task


StepCallback = Callable[[Any, Any, int], None]
"""``callback(task, action, step)``: called after reset (action None, step 0) and after every action."""


def play_episodes(policy, task, episodes: int, on_step: StepCallback | None = None) -> list[dict[str, Any]]:
    """Play ``episodes`` greedy episodes of ``policy`` on a one-env task; returns each episode's final metrics.

    The loop :func:`hrgl_bench.experiment.evaluate.run_episodes` runs for one env, plus the step callback.
    """
    if task.num_envs != 1:
        raise ValueError(f"play_episodes drives one env, the task has {task.num_envs}")
    records = []
    for _ in range(episodes):
        obs = task.reset()
        policy.begin_episodes(task, np.array([0]))
        step = 0
        if on_step is not None:
            on_step(task, None, step)
        while not task.done[0]:
            actions = policy.act(obs, task, explore=False)
            task.step(actions)
            step += 1
            if on_step is not None:
                on_step(task, actions, step)
            obs = task.observe()
        records.append(dict(task.metrics_of(0)))
    return records


# ---------------------------------------------------------------------------------------------------------------
# The run directory's jobs
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TransferJob:
    """One complete job of a run directory, as the transfer evaluation needs it."""

    suite: str
    method: str
    label: str
    base: str
    seed: int
    task: TaskConfig
    checkpoint: Path | None

    @property
    def job_id(self) -> str:
        return f"{self.suite}/{self.method}/seed{self.seed}"


@dataclass(frozen=True)
class SuiteJobs:
    name: str
    milestone: float
    max_steps: int
    jobs: tuple[TransferJob, ...]
    labels: dict[str, str]
    """Method name to its table label, in the suite's order."""
    skipped: tuple[str, ...] = ()
    """Job directories left out (incomplete, failed or unreadable)."""


def load_suite_jobs(out: Path, suites: Sequence[str], methods: Sequence[str] | None = None) -> list[SuiteJobs]:
    """The complete jobs of ``suites`` in the run directory ``out`` (all methods, or those named)."""
    from hrgl_bench.analysis.runs import load_run
    from hrgl_bench.experiment.job import task_from_dict
    from hrgl_bench.runner import results as res

    try:
        run = load_run(Path(out), list(suites))
    except FileNotFoundError as exc:
        raise TransferError(str(exc)) from None
    chosen = []
    for name in suites:
        if name not in run.suites:
            raise TransferError(f"{out} holds no results for suite '{name}' (it has: "
                                f"{', '.join(run.manifest.get('suites', [])) or 'none'}); run `hrgl-bench run "
                                f"--suite {name}` first, or pass --out")
        results = run.suites[name]
        meta = results.meta
        labels = {m["name"]: m.get("label", m["name"]) for m in meta.get("methods", [])}
        if methods is not None:
            unknown = [m for m in methods if m not in labels]
            if unknown:
                raise TransferError(f"unknown method '{unknown[0]}' for suite '{name}' (it has: "
                                    f"{', '.join(labels)})")
        jobs = []
        for record in results.jobs:
            if methods is not None and record.method not in methods:
                continue
            job = record.config["job"]
            task = task_from_dict(job["eval_task"] or job["task"])
            checkpoint = record.root / res.CHECKPOINT
            learned = job["base"] in LEARNED
            if learned and not checkpoint.exists():
                raise TransferError(f"{record.root}: complete job without {res.CHECKPOINT}")
            jobs.append(TransferJob(name, record.method, labels.get(record.method, record.method), job["base"],
                                    int(job["seed"]), task, checkpoint if learned else None))
        if not jobs:
            raise TransferError(f"no complete jobs of suite '{name}'"
                                f"{' for ' + ', '.join(methods) if methods else ''} in {out}")
        chosen.append(SuiteJobs(name, float(meta["milestone"]), int(meta["max_steps"]), tuple(jobs),
                                {m: labels[m] for m in labels if any(j.method == m for j in jobs)},
                                tuple(results.incomplete)))
    return chosen


# ---------------------------------------------------------------------------------------------------------------
# Evaluation units (run in worker processes)
# ---------------------------------------------------------------------------------------------------------------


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
    policy = build_policy(job.base, job.seed, job.task, job.checkpoint, unit.mode, job.method)
    task = make_task(unit.env, job.task, unit.mode, unit.variant, unit.episode_seed)
    records = play_episodes(policy, task, unit.episodes)
    return UnitResult(unit, records, time.perf_counter() - start)


def plan_units(suites: Sequence[SuiteJobs], episodes: int, modes: Sequence[str],
               variants: Sequence[str]) -> list[EvalUnit]:
    """Grid and nominal MuJoCo units of every job and mode, then the robustness variants in the first mode."""
    units = []
    for suite in suites:
        for job in suite.jobs:
            job_modes = [m for m in modes if m != "subgoal" or job.base in HIERARCHICAL]
            if not job_modes:
                continue
            units.append(EvalUnit(job, GRID, "discrete", NOMINAL, episodes))
            units.extend(EvalUnit(job, MUJOCO, mode, NOMINAL, episodes) for mode in job_modes)
            units.extend(EvalUnit(job, MUJOCO, job_modes[0], v, episodes) for v in variants if v != NOMINAL)
    return units


def _init_worker() -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from hrgl_bench.agents.dqn.learner import configure_torch

    configure_torch(1)


def run_parallel(function: Callable, items: Sequence, workers: int,
                 on_done: Callable[[Any], None] | None = None) -> list:
    """``function`` over ``items`` in ``workers`` spawned processes (0: in this process), results in item order.

    Spawned, not forked: a forked copy of the parent's torch threads or GL state is unsafe, and each worker
    creates its own renderer.
    """
    results: list = [None] * len(items)
    if workers == 0:
        for i, item in enumerate(items):
            results[i] = function(item)
            if on_done is not None:
                on_done(results[i])
        return results
    with futures.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker) as pool:
        pending = {pool.submit(function, item): i for i, item in enumerate(items)}
        try:
            for done in futures.as_completed(pending):
                results[pending[done]] = done.result()
                if on_done is not None:
                    on_done(results[pending[done]])
        except BaseException:
            for f in pending:
                f.cancel()
            raise
    return results


# ---------------------------------------------------------------------------------------------------------------
# Aggregation
# ---------------------------------------------------------------------------------------------------------------


def job_metrics(records: Sequence[Mapping[str, Any]], milestone: float, max_steps: int) -> dict[str, float]:
    """Means over a job's episodes; milestone misses count as ``max_steps`` steps (as in the runner's tables)."""
    from hrgl_bench.envs.task import milestone_key

    key = milestone_key(milestone)
    if any(key not in r for r in records):
        raise TransferError(f"episode metrics lack '{key}': the task's milestones do not include {milestone}")

    def mean(values: Iterable[float]) -> float:
        arr = np.asarray(list(values), dtype=np.float64)
        return float(arr.mean()) if arr.size else float("nan")

    reached = [r[key] >= 0 for r in records]
    out = {
        "coverage": mean(r["coverage"] for r in records),
        "landed": mean(float(r["landed"]) for r in records),
        "crashed": mean(float(r["crashed"]) for r in records),
        "cral": mean(r["cral"] for r in records),
        "steps": mean(r["steps"] for r in records),
        "arrival": mean(reached),
        "steps_to_milestone": mean(r[key] if ok else max_steps for r, ok in zip(records, reached, strict=True)),
    }
    if records and "flight_time" in records[0]:
        out.update({
            "flight_time": mean(r["flight_time"] for r in records),
            "energy_kj": mean(r["energy"] / 1000.0 for r in records),
            "nfz_entries": mean(r["nfz_entries"] for r in records),
            "collision": mean(r["termination"] == "collision" for r in records),
            "diverged": mean(r["termination"] == "diverged" for r in records),
        })
    return out


def interval(values: Sequence[float]):
    """Mean over seeds and its 95% stratified-bootstrap CI (the runner's stats module)."""
    from hrgl_bench.analysis.stats import Interval, bootstrap_interval, mean

    clean = [float(v) for v in values if not math.isnan(float(v))]
    if not clean:
        return Interval(float("nan"), float("nan"), float("nan"), 0)
    return bootstrap_interval(np.array(clean), mean)


@dataclass(frozen=True)
class Column:
    key: str
    header: str
    kind: str
    """'rate' (shown x100), 'pp' (a difference of rates, shown in percentage points x100) or 'value'."""


TRANSFER_COLUMNS = (
    Column("coverage_grid", "grid coverage %", "rate"),
    Column("coverage_mujoco", "MuJoCo coverage %", "rate"),
    Column("gap", "gap (pp)", "pp"),
    Column("arrival_grid", "arrival grid %", "rate"),
    Column("arrival_mujoco", "arrival MuJoCo %", "rate"),
    Column("steps_grid", "steps to milestone grid", "value"),
    Column("steps_mujoco", "steps to milestone MuJoCo", "value"),
    Column("flight_time", "flight time s", "value"),
    Column("energy_kj", "energy kJ", "value"),
    Column("crashed", "crashes %", "rate"),
    Column("collision", "collisions %", "rate"),
    Column("nfz_entries", "NFZ entries", "value"),
    Column("landed_grid", "landed grid %", "rate"),
    Column("landed_mujoco", "landed MuJoCo %", "rate"),
)


@dataclass(frozen=True)
class TableRow:
    method: str
    label: str
    mode: str
    seeds: int
    cells: dict[str, Any]
    """Column key to :class:`~hrgl_bench.analysis.stats.Interval`."""


@dataclass(frozen=True)
class SuiteTables:
    suite: str
    milestone: float
    transfer: tuple[TableRow, ...]
    robustness: tuple[TableRow, ...]
    variants: tuple[str, ...]
    robust_mode: str
    hierarchical: frozenset[str]
    """The suite's hierarchical methods (the gap goal's rows)."""


def _per_seed(results: Mapping[tuple, dict[str, float]], suite: str, method: str, env: str, mode: str,
              variant: str) -> dict[int, dict[str, float]]:
    return {key[2]: metrics for key, metrics in results.items()
            if key[0] == suite and key[1] == method and key[3] == env and key[4] == mode and key[5] == variant}


def _paired(a: Mapping[int, dict[str, float]], b: Mapping[int, dict[str, float]], key: str) -> list[float]:
    return [a[s][key] - b[s][key] for s in sorted(set(a) & set(b))]


def _column(per_seed: Mapping[int, dict[str, float]], key: str) -> list[float]:
    return [per_seed[s].get(key, float("nan")) for s in sorted(per_seed)]


def transfer_row(results: Mapping[tuple, dict[str, float]], suite: SuiteJobs, method: str, mode: str) -> TableRow:
    grid = _per_seed(results, suite.name, method, GRID, "discrete", NOMINAL)
    flown = _per_seed(results, suite.name, method, MUJOCO, mode, NOMINAL)
    cells = {
        "coverage_grid": interval(_column(grid, "coverage")),
        "coverage_mujoco": interval(_column(flown, "coverage")),
        "gap": interval(_paired(flown, grid, "coverage")),
        "arrival_grid": interval(_column(grid, "arrival")),
        "arrival_mujoco": interval(_column(flown, "arrival")),
        "steps_grid": interval(_column(grid, "steps_to_milestone")),
        "steps_mujoco": interval(_column(flown, "steps_to_milestone")),
        "landed_grid": interval(_column(grid, "landed")),
        "landed_mujoco": interval(_column(flown, "landed")),
    }
    for key in ("flight_time", "energy_kj", "crashed", "collision", "nfz_entries"):
        cells[key] = interval(_column(flown, key))
    return TableRow(method, suite.labels[method], mode, len(flown), cells)


def robustness_row(results: Mapping[tuple, dict[str, float]], suite: SuiteJobs, method: str, mode: str,
                   variants: Sequence[str]) -> TableRow:
    nominal = _per_seed(results, suite.name, method, MUJOCO, mode, NOMINAL)
    cells: dict[str, Any] = {}
    for name in variants:
        flown = _per_seed(results, suite.name, method, MUJOCO, mode, name)
        cells[f"{name}:coverage"] = interval(_column(flown, "coverage"))
        cells[f"{name}:change"] = interval(_paired(flown, nominal, "coverage"))
        cells[f"{name}:crashed"] = interval(_column(flown, "crashed"))
        cells[f"{name}:landed"] = interval(_column(flown, "landed"))
    return TableRow(method, suite.labels[method], mode, len(nominal), cells)


def build_tables(results: Mapping[tuple, dict[str, float]], suites: Sequence[SuiteJobs], modes: Sequence[str],
                 variants: Sequence[str]) -> list[SuiteTables]:
    tables = []
    chosen = (NOMINAL, *[v for v in variants if v != NOMINAL])
    for suite in suites:
        transfer, robust = [], []
        bases = {j.method: j.base for j in suite.jobs}
        for mode in modes:
            for method in suite.labels:
                if mode == "subgoal" and bases[method] not in HIERARCHICAL:
                    continue
                transfer.append(transfer_row(results, suite, method, mode))
        robust_mode = modes[0]
        for method in suite.labels:
            job_mode = robust_mode if robust_mode != "subgoal" or bases[method] in HIERARCHICAL else None
            if job_mode is not None:
                robust.append(robustness_row(results, suite, method, job_mode, chosen))
        hierarchical = frozenset(m for m, b in bases.items() if b in HIERARCHICAL)
        tables.append(SuiteTables(suite.name, suite.milestone, tuple(transfer), tuple(robust), chosen, robust_mode,
                                  hierarchical))
    return tables


# ---------------------------------------------------------------------------------------------------------------
# Formatting and files
# ---------------------------------------------------------------------------------------------------------------


def _scale(kind: str) -> float:
    return 100.0 if kind in ("rate", "pp") else 1.0


def format_interval(value, kind: str) -> str:
    """``point [low, high]`` (rates in %, differences in signed percentage points); '-' without data."""
    if value.n == 0 or math.isnan(value.point):
        return "-"
    s = _scale(kind)
    sign = "+" if kind == "pp" else ""
    return f"{value.point * s:{sign}.1f} [{value.low * s:{sign}.1f}, {value.high * s:{sign}.1f}]"


def _markdown(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines.extend("| " + " | ".join(row) + " |" for row in rows)
    return "\n".join(lines)


def transfer_markdown(table: SuiteTables) -> str:
    headers = ["method", "mode", "seeds", *(c.header for c in TRANSFER_COLUMNS)]
    rows = [[r.label, r.mode, str(r.seeds), *(format_interval(r.cells[c.key], c.kind) for c in TRANSFER_COLUMNS)]
            for r in table.transfer]
    title = (f"### {table.suite}: grid to MuJoCo transfer (mean over seeds [95% CI]; milestone "
             f"{table.milestone:.0%}; gap = MuJoCo - grid coverage of the same episodes)")
    return f"{title}\n\n{_markdown(headers, rows)}\n"


def robustness_markdown(table: SuiteTables) -> str:
    headers = ["method", "mode", "seeds", *(f"{v}: coverage %{'' if v == NOMINAL else ' (change pp)'}; crashes %"
                                            for v in table.variants)]
    rows = [[r.label, r.mode, str(r.seeds), *(_robustness_cell(r, v) for v in table.variants)]
            for r in table.robustness]
    from hrgl_bench.envs.quadrotor.disturbances import VARIANTS

    legend = "; ".join(f"{v}: {VARIANTS[v].label}" for v in table.variants if v != NOMINAL)
    title = f"### {table.suite}: robustness in MuJoCo, {table.robust_mode} mode (mean over seeds [95% CI])"
    return f"{title}\n\n{_markdown(headers, rows)}\n\nVariants: {legend}.\n"


def _robustness_cell(row: TableRow, variant_name: str) -> str:
    text = format_interval(row.cells[f"{variant_name}:coverage"], "rate")
    change, crashed = row.cells[f"{variant_name}:change"], row.cells[f"{variant_name}:crashed"]
    if variant_name != NOMINAL and change.n:
        text += f" ({change.point * 100:+.1f})"
    return text + (f"; {crashed.point * 100:.0f}" if crashed.n else "")


def goal_line(table: SuiteTables) -> str:
    """The issue's goal, checked: the hierarchical methods' discrete-mode gap within GAP_GOAL_PP points."""
    rows = [r for r in table.transfer if r.mode == "discrete" and r.method in table.hierarchical]
    if not rows:
        return f"{table.suite}: no hierarchical method in discrete mode to check the transfer gap goal"
    parts, ok = [], True
    for r in rows:
        gap = r.cells["gap"]
        parts.append(f"{r.label} {format_interval(gap, 'pp')} pp")
        ok = ok and gap.n > 0 and abs(gap.point) * 100 <= GAP_GOAL_PP
    verdict = "within" if ok else "NOT within"
    return (f"{table.suite}: discrete-mode transfer gap of the hierarchical methods: {'; '.join(parts)} -> "
            f"{verdict} {GAP_GOAL_PP:g} pp")


def _rows_csv(table: SuiteTables, rows: Sequence[TableRow]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["suite", "method", "label", "mode", "seeds", "metric", "point", "low", "high", "n"])
    for r in rows:
        for key, value in r.cells.items():
            writer.writerow([table.suite, r.method, r.label, r.mode, r.seeds, key, value.point, value.low,
                             value.high, value.n])
    return buffer.getvalue()


def _episodes_csv(units: Sequence[UnitResult]) -> str:
    keys: list[str] = []
    for result in units:
        for record in result.records:
            keys.extend(k for k in record if k not in keys)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["suite", "method", "seed", "env", "mode", "variant", "episode", *keys])
    for result in units:
        for i, record in enumerate(result.records):
            writer.writerow([*result.unit.key, i, *(record.get(k, "") for k in keys)])
    return buffer.getvalue()


def _row_json(row: TableRow) -> dict[str, Any]:
    return {"method": row.method, "label": row.label, "mode": row.mode, "seeds": row.seeds,
            "cells": {k: v.as_dict() for k, v in row.cells.items()}}


def write_outputs(out: Path, tables: Sequence[SuiteTables], units: Sequence[UnitResult],
                  settings: Mapping[str, Any]) -> list[Path]:
    """The transfer files under ``out/transfer/`` (atomic writes); returns their paths."""
    from hrgl_bench.runner.results import atomic_write_json, atomic_write_text

    folder = Path(out) / TRANSFER_DIR
    written = []
    for table in tables:
        written.append(atomic_write_text(folder / f"{table.suite}_transfer.md",
                                         transfer_markdown(table) + "\n" + goal_line(table) + "\n"))
        written.append(atomic_write_text(folder / f"{table.suite}_transfer.csv", _rows_csv(table, table.transfer)))
        written.append(atomic_write_text(folder / f"{table.suite}_robustness.md", robustness_markdown(table)))
        written.append(atomic_write_text(folder / f"{table.suite}_robustness.csv",
                                         _rows_csv(table, table.robustness)))
    written.append(atomic_write_text(folder / "episodes.csv", _episodes_csv(units)))
    document = {
        "settings": dict(settings),
        "suites": {t.suite: {"milestone": t.milestone, "robust_mode": t.robust_mode, "variants": list(t.variants),
                             "transfer": [_row_json(r) for r in t.transfer],
                             "robustness": [_row_json(r) for r in t.robustness], "goal": goal_line(t)}
                   for t in tables},
        "units": [{"suite": u.unit.job.suite, "method": u.unit.job.method, "seed": u.unit.job.seed,
                   "env": u.unit.env, "mode": u.unit.mode, "variant": u.unit.variant,
                   "episode_seed": u.unit.episode_seed, "wall_time": u.wall_time, "episodes": u.records}
                  for u in units],
    }
    written.append(atomic_write_json(folder / "transfer.json", document))
    return written


# ---------------------------------------------------------------------------------------------------------------
# The transfer command
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TransferOptions:
    suites: tuple[str, ...]
    out: Path | None = None
    profile: str = "quick"
    episodes: int = DEFAULT_EPISODES
    modes: tuple[str, ...] = ("discrete",)
    variants: tuple[str, ...] = ("wind", "mass", "thrust", "noise")
    methods: tuple[str, ...] | None = None
    workers: int = 2
    video: bool = False
    mcap: bool = False
    video_settings: VideoSettings | None = None
    suite_dirs: tuple[Path, ...] | None = None


@dataclass(frozen=True)
class TransferReport:
    out: Path
    tables: tuple[SuiteTables, ...]
    units: tuple[UnitResult, ...]
    files: tuple[Path, ...]
    videos: tuple[RolloutReport, ...]


def resolve_run_dir(options: TransferOptions) -> Path:
    """``--out``, else the run directory ``hrgl-bench run`` uses for these suites and profile."""
    from hrgl_bench.runner.profiles import check_profile
    from hrgl_bench.runner.run import default_out
    from hrgl_bench.runner.suites import SuiteError, UnknownNameError, load_suites

    try:
        check_profile(options.profile)
        suites = load_suites(list(options.suites), list(options.suite_dirs) if options.suite_dirs else None)
    except (SuiteError, UnknownNameError, ValueError) as exc:
        raise TransferError(str(exc)) from None
    return Path(options.out) if options.out is not None else default_out(suites, options.profile)


def check_options(options: TransferOptions) -> None:
    from hrgl_bench.envs.quadrotor.disturbances import VARIANTS

    if options.episodes < 1:
        raise TransferError(f"--episodes must be >= 1, got {options.episodes}")
    if options.workers < 0:
        raise TransferError(f"--workers must be >= 0, got {options.workers}")
    if not options.modes or any(m not in MODES for m in options.modes):
        raise TransferError(f"modes must be among {', '.join(MODES)}, got {', '.join(options.modes) or 'none'}")
    unknown = [v for v in options.variants if v not in VARIANTS]
    if unknown:
        raise TransferError(f"unknown robustness variant '{unknown[0]}' (valid: {', '.join(VARIANTS)})")


def run_transfer(options: TransferOptions, err: TextIO | None = None) -> TransferReport:
    """Evaluate every job of the suites on the grid and in MuJoCo, build and write the tables (and videos)."""
    err = err or sys.stderr
    check_options(options)
    out = resolve_run_dir(options)
    suites = load_suite_jobs(out, options.suites, options.methods)
    for suite in suites:
        for skipped in suite.skipped:
            print(f"hrgl-bench transfer: skipping incomplete job {skipped}", file=err)
    units = plan_units(suites, options.episodes, options.modes, options.variants)
    if not units:
        raise TransferError(f"nothing to evaluate: mode(s) {', '.join(options.modes)} fit none of the jobs")
    print(f"hrgl-bench transfer: {len(units)} evaluations of {options.episodes} episodes, {options.workers} "
          f"workers, run {out}", file=err, flush=True)
    results = evaluate_units(units, options.workers, err)
    by_suite = {s.name: s for s in suites}
    metrics = {r.unit.key: job_metrics(r.records, by_suite[r.unit.job.suite].milestone,
                                       by_suite[r.unit.job.suite].max_steps) for r in results}
    tables = build_tables(metrics, suites, options.modes, options.variants)
    settings = {"run": str(out), "episodes": options.episodes, "modes": list(options.modes),
                "variants": list(options.variants), "eval_seed_base": EVAL_SEED_BASE,
                "subgoal_reach_cells": SUBGOAL_REACH_CELLS, "statistic": "mean over seeds, 95% stratified bootstrap"}
    files = write_outputs(out, tables, results, settings)
    videos = render_showcases(out, suites, options, err) if options.video or options.mcap else []
    return TransferReport(out, tuple(tables), tuple(results), tuple(files), tuple(videos))


def evaluate_units(units: Sequence[EvalUnit], workers: int, err: TextIO) -> list[UnitResult]:
    """Every unit's episodes (in ``workers`` processes), in the units' order, with a progress line each."""
    finished = []

    def progress(result: UnitResult) -> None:
        finished.append(result)
        coverage = np.mean([r["coverage"] for r in result.records])
        print(f"  [{len(finished)}/{len(units)}] {result.unit.describe()}: coverage {coverage:.1%} "
              f"({result.wall_time:.1f} s)", file=err, flush=True)

    # MuJoCo units first: they are the long ones, so the pool ends on short grid units.
    order = sorted(range(len(units)), key=lambda i: units[i].env == GRID)
    done = run_parallel(evaluate_unit, [units[i] for i in order], workers, progress)
    return [result for _, result in sorted(zip(order, done, strict=True), key=lambda pair: pair[0])]


def render_run_videos(options: TransferOptions, err: TextIO | None = None) -> list[RolloutReport]:
    """Only the rollouts of :func:`render_showcases` (``run --video`` without ``--transfer``)."""
    err = err or sys.stderr
    check_options(options)
    out = resolve_run_dir(options)
    return render_showcases(out, load_suite_jobs(out, options.suites, options.methods), options, err)


def print_tables(report: TransferReport, stream: TextIO) -> None:
    for table in report.tables:
        print(transfer_markdown(table), file=stream)
        print(goal_line(table) + "\n", file=stream)
        print(robustness_markdown(table), file=stream)


# ---------------------------------------------------------------------------------------------------------------
# Rollout videos and MCAP logs
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VideoSettings:
    """How a MuJoCo rollout becomes a video: the size of each view, the frame rate and the playback speed."""

    width: int = 480
    height: int = 360
    fps: float = 10.0
    speed: float = 10.0
    """Simulated seconds per second of video: a frame every ``speed / fps`` simulated seconds."""

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16:
            raise ValueError(f"views must be at least 16x16 pixels, got {self.width}x{self.height}")
        if not (self.fps > 0 and self.speed > 0):
            raise ValueError(f"fps and speed must be positive, got {self.fps} and {self.speed}")

    @property
    def frame_period(self) -> float:
        return self.speed / self.fps


@dataclass(frozen=True)
class RolloutReport:
    """What :func:`render_rollout` wrote."""

    metrics: dict[str, Any]
    video: Path | None = None
    frames: int = 0
    size: tuple[int, int] = (0, 0)
    fps: float = 0.0
    mcap: Path | None = None
    gl_renderer: str | None = None
    wall_time: float = 0.0


def _agent_of(policy):
    from hrgl_bench.agents.hierarchy.agent import HierarchicalAgent

    inner = policy.agent if isinstance(policy, SubgoalWaypointPolicy) else policy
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


class _FrameRecorder:
    """Renders a frame every ``period`` simulated seconds (a tick hook) and on demand."""

    def __init__(self, task, policy, renderer, writer, period: float, caption: str):
        self.task, self.policy, self.renderer, self.writer = task, policy, renderer, writer
        self.period, self.caption = period, caption
        self.next_time = 0.0
        self.trail: list[np.ndarray] = []
        self.frames = 0

    def tick(self, task) -> None:
        if task.data.time >= self.next_time:
            self.capture()

    def capture(self) -> None:
        task = self.task
        self.next_time = float(task.data.time) + self.period
        self.trail.append(task.follower.position)
        subgoal, landmarks = plan_cells(self.policy, task)
        altitude = task.quad.altitude
        frame = self.renderer.render(
            task.data, uncovered=task.coverage.uncovered_map(0), trail=np.array(self.trail),
            subgoal=None if subgoal is None else (*task.frame.cell_to_xy(*subgoal), altitude),
            landmarks=[(*task.frame.cell_to_xy(*cell), altitude) for cell in landmarks],
            caption=f"{self.caption}  t {task.data.time:5.1f} s  coverage {task.metrics_of(0)['coverage']:.0%}")
        self.writer.write(frame)
        self.frames += 1


class _McapStepLogger:
    """Logs the rollout's pose, action, metrics, coverage and plan after every action."""

    def __init__(self, logger, policy):
        self.logger, self.policy = logger, policy

    def __call__(self, task, action, step: int) -> None:
        state = task.metrics_of(0)
        subgoal, landmarks = plan_cells(self.policy, task)
        label = ""
        if action is not None and np.asarray(action).size == 1:
            action = int(np.asarray(action).reshape(-1)[0])
            label = task.actions[action].name
        elif action is not None:
            action = np.asarray(action, dtype=np.float64).reshape(-1).tolist()
        adr = task.follower.binding.qpos_adr
        self.logger.log_step(int(round(float(task.data.time) * 1e9)), task.follower.position,
                             task.data.qpos[adr + 3:adr + 7].copy(),
                             action, state, action_label=label, uncovered=task.coverage.uncovered_map(0),
                             subgoal_cell=subgoal, landmarks_cells=landmarks)
        if task.done[0]:
            self.logger.log_episode_summary(state)


class _StepHandler:
    """The per-action callback of a rendered rollout: the first and last frames, and the MCAP log."""

    def __init__(self, recorder: _FrameRecorder | None, log_step: _McapStepLogger | None):
        self.recorder, self.log_step = recorder, log_step

    def __call__(self, task, action, step: int) -> None:
        if self.recorder is not None and (step == 0 or task.done[0]):
            # The first frame shows the start, the last one the end state, whatever the frame clock says.
            if step == 0:
                self.recorder.trail.clear()
            self.recorder.capture()
        if self.log_step is not None:
            self.log_step(task, action, step)


def render_rollout(policy, task_config: TaskConfig, *, video: Path | None, mcap: Path | None = None,
                   mode: str = "discrete", variant_name: str = NOMINAL, episode_seed: int = EVAL_SEED_BASE,
                   settings: VideoSettings | None = None, caption: str = "",
                   err: TextIO | None = None) -> RolloutReport:
    """Fly one evaluation episode of ``policy`` in MuJoCo and write it as an H.264 MP4 (top and chase views side
    by side, covered cells tinted, the trail, the current subgoal and landmarks) and/or an MCAP log.

    The renderer and its GL context are made here, in the calling process; the GL renderer is logged to ``err``.
    """
    from hrgl_bench.media.mcap_log import RolloutLogger
    from hrgl_bench.media.mujoco_frames import MujocoFrameRenderer
    from hrgl_bench.media.video import VideoWriter

    if video is None and mcap is None:
        raise ValueError("render_rollout needs a video path, an MCAP path or both")
    err = err or sys.stderr
    settings = settings or VideoSettings()
    start = time.perf_counter()
    task = make_task(MUJOCO, task_config, mode, variant_name, episode_seed,
                     render_size=(settings.height, settings.width) if video is not None else None)
    renderer = writer = recorder = logger = None
    gl_renderer = None
    try:
        if mcap is not None:
            logger = RolloutLogger(mcap, task.map, targets=task.coverage.target_map(0), altitude=task.quad.altitude)
        if video is not None:
            renderer = MujocoFrameRenderer(task.model, settings.width, settings.height,
                                           target_geom_ids=task.scene.target_geom_ids(task.model))
            gl_renderer = renderer.gl_renderer
            print(f"GL renderer: {gl_renderer}", file=err, flush=True)
            writer = VideoWriter(video, settings.fps, renderer.size)
            recorder = _FrameRecorder(task, policy, renderer, writer, settings.frame_period, caption)
            task.tick_hooks.append(recorder.tick)
        handler = _StepHandler(recorder, None if logger is None else _McapStepLogger(logger, policy))
        metrics = play_episodes(policy, task, 1, handler)[0]
    except BaseException as exc:
        if logger is not None:
            logger.close(error=f"{type(exc).__name__}: {exc}")
        raise
    finally:
        if writer is not None:
            writer.close()
        if renderer is not None:
            renderer.close()
        task.close()
    if logger is not None:
        logger.close()
    return RolloutReport(metrics, video, writer.frames if writer else 0, writer.size if writer else (0, 0),
                         settings.fps if video else 0.0, mcap, gl_renderer, time.perf_counter() - start)


def render_grid(policy, task_config: TaskConfig, video: Path, *, mcap: Path | None = None,
                episode_seed: int = EVAL_SEED_BASE, fps: float = 5.0) -> RolloutReport:
    """One grid evaluation episode of ``policy`` as an MP4 (and an MCAP log), with its subgoal and landmarks."""
    from hrgl_bench.envs.grid.core import GridCore
    from hrgl_bench.media.mcap_log import log_grid_rollout
    from hrgl_bench.media.video import render_grid_rollout

    start = time.perf_counter()

    def overlay(step) -> dict[str, Any]:
        subgoal, landmarks = plan_cells(policy, step.core)
        return {"subgoal_cell": subgoal, "landmarks": landmarks}

    result = render_grid_rollout(policy, GridCore(task_config, 1, seed=episode_seed), video, fps=fps,
                                 overlay_fn=overlay)
    if mcap is not None:
        # The same episode again (the core is seeded alike), logged instead of drawn.
        log_grid_rollout(policy, GridCore(task_config, 1, seed=episode_seed), mcap, overlay_fn=overlay)
    return RolloutReport(result.episodes[0] if result.episodes else {}, Path(video), result.frames, result.size, fps,
                         None if mcap is None else Path(mcap), None, time.perf_counter() - start)


@dataclass(frozen=True)
class ShowcaseUnit:
    """One rollout of a job rendered to a video and/or logged to MCAP (run in a worker)."""

    job: TransferJob
    video: Path | None
    mcap: Path | None
    settings: VideoSettings


def render_showcase(unit: ShowcaseUnit) -> RolloutReport:
    job = unit.job
    policy = build_policy(job.base, job.seed, job.task, job.checkpoint, "discrete", job.method)
    report = render_rollout(policy, job.task, video=unit.video, mcap=unit.mcap,
                            episode_seed=EVAL_SEED_BASE + job.seed, settings=unit.settings,
                            caption=f"{job.suite} {job.label} seed {job.seed}")
    return report


def render_showcases(out: Path, suites: Sequence[SuiteJobs], options: TransferOptions,
                     err: TextIO) -> list[RolloutReport]:
    """One rollout per (suite, method), the first seed's job, discrete mode: ``OUT/videos/<suite>_<method>.mp4``
    (``--video``) and ``OUT/transfer/mcap/<suite>_<method>.mcap`` (``--mcap``)."""
    settings = options.video_settings or VideoSettings()
    units = []
    for suite in suites:
        for method in suite.labels:
            job = min((j for j in suite.jobs if j.method == method), key=lambda j: j.seed)
            name = f"{suite.name}_{method}"
            units.append(ShowcaseUnit(job, Path(out) / VIDEO_DIR / f"{name}.mp4" if options.video else None,
                                      Path(out) / TRANSFER_DIR / "mcap" / f"{name}.mcap" if options.mcap else None,
                                      settings))

    def progress(report: RolloutReport) -> None:
        wrote = ", ".join(str(p) for p in (report.video, report.mcap) if p is not None)
        print(f"  wrote {wrote} ({report.frames} frames, {report.wall_time:.1f} s)", file=err, flush=True)

    print(f"hrgl-bench: rendering {len(units)} rollouts", file=err, flush=True)
    return run_parallel(render_showcase, units, options.workers, progress)


# ---------------------------------------------------------------------------------------------------------------
# Command line: transfer and render
# ---------------------------------------------------------------------------------------------------------------


def _names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected comma-separated names")
    return names


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return value


def _modes(text: str) -> tuple[str, ...]:
    if text == "both":
        return MODES
    if text not in MODES:
        raise argparse.ArgumentTypeError(f"expected discrete, subgoal or both, got {text}")
    return (text,)


def _variants(text: str) -> tuple[str, ...]:
    return () if text.strip() == "none" else _names(text)


def add_video_arguments(parser: argparse.ArgumentParser, width: int, height: int) -> None:
    parser.add_argument("--width", type=_positive, default=width, help="width of each view (default: %(default)s)")
    parser.add_argument("--height", type=_positive, default=height,
                        help="height of each view (default: %(default)s)")
    parser.add_argument("--fps", type=float, default=10.0, help="video frame rate (default: %(default)s)")
    parser.add_argument("--speed", type=float, default=10.0,
                        help="simulated seconds per video second (default: %(default)s)")


def video_settings(args: argparse.Namespace) -> VideoSettings:
    try:
        return VideoSettings(args.width, args.height, args.fps, args.speed)
    except ValueError as exc:
        raise TransferError(str(exc)) from None


def add_transfer_arguments(parser: argparse.ArgumentParser, *, standalone: bool) -> None:
    """The transfer options; ``standalone`` adds those ``run`` already has (--suite, --out, --profile...)."""
    from hrgl_bench.envs.quadrotor.disturbances import VARIANTS
    from hrgl_bench.runner.profiles import DEFAULT_PROFILE, PROFILES

    prefix = "" if standalone else "transfer-"
    if standalone:
        parser.add_argument("--suite", required=True, type=_names, metavar="NAMES",
                            help="comma-separated suites whose run directory to evaluate")
        parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                            help="the run directory (default: the one `hrgl-bench run` uses, runs/<suites>-<profile>)")
        parser.add_argument("--profile", choices=list(PROFILES), default=DEFAULT_PROFILE,
                            help="profile of the run, for the default --out (default: %(default)s)")
        parser.add_argument("--methods", type=_names, default=None, metavar="NAMES",
                            help="evaluate only these methods (default: all)")
        parser.add_argument("--workers", type=int, default=2, metavar="N",
                            help="worker processes; 0 evaluates in this process (default: %(default)s)")
        parser.add_argument("--video", action="store_true",
                            help="also render one rollout per (suite, method) into DIR/videos/")
        add_video_arguments(parser, 480, 360)
    parser.add_argument(f"--{prefix}episodes", dest="transfer_episodes", type=_positive, default=DEFAULT_EPISODES,
                        metavar="N", help="episodes per job and variant (default: %(default)s)")
    parser.add_argument(f"--{prefix}mode", dest="transfer_mode", type=_modes, default=("discrete",),
                        metavar="MODE", help="discrete (the agent unchanged), subgoal (the high level's subgoals "
                                             "flown as waypoints) or both (default: discrete)")
    parser.add_argument(f"--{prefix}variants", dest="transfer_variants", type=_variants,
                        default=tuple(v for v in VARIANTS if v != NOMINAL), metavar="NAMES",
                        help="robustness variants, or none (default: " + ",".join(v for v in VARIANTS
                                                                                  if v != NOMINAL) + ")")
    parser.add_argument(f"--{prefix}mcap", dest="transfer_mcap", action="store_true",
                        help="log one rollout per (suite, method) to DIR/transfer/mcap/ for Foxglove")


def add_transfer_parser(sub) -> None:
    parser = sub.add_parser(
        "transfer", help="fly the grid-trained agents of a run in the MuJoCo quadrotor: transfer and robustness",
        description="Evaluate every complete job of the suites' run directory on the grid and in the MuJoCo "
                    "quadrotor variant on the same task (paired episodes), print per-suite transfer tables (grid "
                    "vs continuous coverage and their gap, milestone, flight time, energy, crashes, NFZ entries, "
                    "landing) and robustness tables (coverage under wind gusts, mass and thrust errors, position "
                    "noise), mean over seeds with 95% bootstrap CIs, and write them to DIR/transfer/.",
        epilog="example: hrgl-bench transfer --suite urban --profile quick --mode both --video")
    add_transfer_arguments(parser, standalone=True)
    parser.set_defaults(handler=_transfer_command)


def options_from_args(args: argparse.Namespace, *, video: bool, out: Path | None = None) -> TransferOptions:
    return TransferOptions(suites=tuple(args.suite), out=out if out is not None else args.out, profile=args.profile,
                           episodes=args.transfer_episodes, modes=tuple(args.transfer_mode),
                           variants=tuple(args.transfer_variants), methods=args.methods,
                           workers=args.workers, video=video, mcap=args.transfer_mcap,
                           video_settings=video_settings(args) if hasattr(args, "width") else None)


def transfer_command(options: TransferOptions, out_stream: TextIO, err: TextIO) -> int:
    """Run the transfer evaluation and print its tables; returns an exit status."""
    from hrgl_bench.runner.results import OutputError
    from hrgl_bench.storage import CheckpointError

    try:
        report = run_transfer(options, err)
    except (TransferError, CheckpointError, FileNotFoundError) as exc:
        print(f"hrgl-bench transfer: {exc}", file=err)
        return EXIT_USAGE
    except (OutputError, OSError) as exc:
        print(f"hrgl-bench transfer: cannot write the results: {exc}", file=err)
        return EXIT_OUTPUT
    print_tables(report, out_stream)
    print(f"hrgl-bench transfer: tables in {report.out / TRANSFER_DIR}"
          + (f", videos in {report.out / VIDEO_DIR}" if options.video else ""), file=err)
    return EXIT_OK


def _transfer_command(args: argparse.Namespace) -> int:
    try:
        options = options_from_args(args, video=args.video)
    except TransferError as exc:
        print(f"hrgl-bench transfer: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return transfer_command(options, sys.stdout, sys.stderr)


def add_render_parser(sub) -> None:
    from hrgl_bench.runner.profiles import DEFAULT_PROFILE, PROFILES

    parser = sub.add_parser(
        "render", help="render one evaluation rollout of a trained agent to an MP4 (MuJoCo, or the grid)",
        description="Fly one evaluation episode of a suite's method in the MuJoCo quadrotor and write an H.264 MP4 "
                    "with the top-down and chase views side by side (covered cells tinted, the trail, the current "
                    "subgoal and landmarks), or with --grid the grid rollout. Learned methods load the job's "
                    "checkpoint.pt from the run directory, or --checkpoint; classical references need none. The GL "
                    "renderer in use is logged to stderr.",
        epilog="example: hrgl-bench render --suite urban --method hrgl --out hrgl.mp4")
    parser.add_argument("--suite", required=True, metavar="NAME", help="suite whose task to fly")
    parser.add_argument("--method", required=True, metavar="NAME", help="a method of the suite")
    parser.add_argument("--checkpoint", type=Path, default=None, metavar="PATH",
                        help="the agent's checkpoint (default: the job's in the run directory)")
    parser.add_argument("--seed", type=int, default=None, metavar="S",
                        help="the job's seed (default: the suite's first); the episode is the evaluation's first")
    parser.add_argument("--run", type=Path, default=None, metavar="DIR",
                        help="run directory (default: runs/<suite>-<profile>)")
    parser.add_argument("--profile", choices=list(PROFILES), default=DEFAULT_PROFILE,
                        help="profile of the run, for the default --run (default: %(default)s)")
    parser.add_argument("--mode", choices=list(MODES), default="discrete", help="MuJoCo mode (default: discrete)")
    parser.add_argument("--variant", default=NOMINAL, help="robustness variant to fly in (default: nominal)")
    parser.add_argument("--grid", action="store_true", help="render the grid rollout instead")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE", help="the MP4 to write")
    parser.add_argument("--mcap", type=Path, default=None, metavar="FILE", help="also log the rollout to MCAP")
    add_video_arguments(parser, 640, 480)
    parser.set_defaults(handler=_render_command)


@dataclass(frozen=True)
class RenderRequest:
    suite: str
    method: str
    out: Path
    checkpoint: Path | None = None
    seed: int | None = None
    run: Path | None = None
    profile: str = "quick"
    mode: str = "discrete"
    variant: str = NOMINAL
    grid: bool = False
    mcap: Path | None = None
    settings: VideoSettings = field(default_factory=VideoSettings)
    suite_dirs: tuple[Path, ...] | None = None


def _job_spec(suite, method: str, seed: int | None, profile: str):
    """The runner's job spec of (suite, method, seed)."""
    if method not in suite.methods:
        raise TransferError(f"unknown method '{method}' for suite '{suite.name}' (it has: {', '.join(suite.methods)})")
    listed = suite.header.seeds
    seed = listed[0] if seed is None else seed
    if seed < 0:
        raise TransferError(f"--seed must be >= 0, got {seed}")
    count = len(listed) if seed in listed else len(listed) + max(0, seed - max(listed))
    for spec in suite.jobs(profile, [method], count):
        if spec.seed == seed:
            return spec
    raise TransferError(f"seed {seed} is not a seed of suite '{suite.name}' (its seeds: {list(listed)} and the "
                        f"integers after them)")


def render_request(request: RenderRequest, err: TextIO) -> RolloutReport:
    """Resolve the suite, method, seed and checkpoint of a render and render it."""
    from hrgl_bench.envs.quadrotor.disturbances import variant
    from hrgl_bench.runner.profiles import check_profile
    from hrgl_bench.runner.results import CHECKPOINT, JobPaths
    from hrgl_bench.runner.run import default_out
    from hrgl_bench.runner.suites import SuiteError, UnknownNameError, find_suite, load_suite

    try:
        check_profile(request.profile)
        suite = load_suite(find_suite(request.suite, list(request.suite_dirs) if request.suite_dirs else None))
        variant(request.variant)
    except (SuiteError, UnknownNameError, ValueError) as exc:
        raise TransferError(str(exc)) from None
    spec = _job_spec(suite, request.method, request.seed, request.profile)
    task = spec.eval_task or spec.task
    checkpoint = None
    if spec.base in LEARNED:
        run = request.run if request.run is not None else default_out([suite], request.profile)
        checkpoint = request.checkpoint or JobPaths.of(run, spec).checkpoint
        if not Path(checkpoint).exists():
            hint = (f"train it with `hrgl-bench run --suite {suite.name} --methods {spec.method} --profile "
                    f"{request.profile}` or pass --checkpoint" if request.checkpoint is None else "")
            raise TransferError(f"checkpoint not found: {checkpoint}" + (f"; {hint}" if hint else "")
                                + ("" if request.checkpoint else f" (the job's {CHECKPOINT} in {run})"))
    elif request.checkpoint is not None:
        raise TransferError(f"method '{spec.method}' is the classical reference '{spec.base}': it has no checkpoint")
    mode = "discrete" if request.grid else request.mode
    policy = build_policy(spec.base, spec.seed, task, checkpoint, mode, spec.method)
    episode_seed = EVAL_SEED_BASE + spec.seed
    if request.grid:
        return render_grid(policy, task, request.out, mcap=request.mcap, episode_seed=episode_seed)
    label = suite.methods[spec.method].label
    return render_rollout(policy, task, video=request.out, mcap=request.mcap, mode=mode,
                          variant_name=request.variant, episode_seed=episode_seed, settings=request.settings,
                          caption=f"{suite.name} {label} seed {spec.seed} {mode}", err=err)


def _render_command(args: argparse.Namespace) -> int:
    from hrgl_bench.storage import CheckpointError

    try:
        request = RenderRequest(args.suite, args.method, args.out, args.checkpoint, args.seed, args.run,
                                args.profile, args.mode, args.variant, args.grid, args.mcap, video_settings(args))
        report = render_request(request, sys.stderr)
    except (TransferError, CheckpointError, FileNotFoundError) as exc:
        print(f"hrgl-bench render: {exc}", file=sys.stderr)
        return EXIT_USAGE
    metrics = report.metrics
    outcome = metrics.get("termination") or next(
        (word for word in ("landed", "crashed") if metrics.get(word)), "ended")
    print(f"wrote {report.video} ({report.frames} frames, {report.size[0]}x{report.size[1]}, {report.fps:g} fps)"
          + (f" and {report.mcap}" if report.mcap else "")
          + f": coverage {metrics.get('coverage', float('nan')):.1%}, {outcome}, {metrics.get('steps', 0)} steps, "
            f"{report.wall_time:.1f} s")
    return EXIT_OK


TRANSFER_COMMANDS = (add_transfer_parser, add_render_parser)
"""Subcommand adders for the ``hrgl-bench`` parser."""


def add_run_transfer_arguments(parser: argparse.ArgumentParser) -> None:
    """``run``'s switches: ``--transfer`` (the transfer evaluation after the run) and ``--video``."""
    group = parser.add_argument_group("transfer to MuJoCo (after the run)")
    group.add_argument("--transfer", action="store_true",
                       help="then evaluate every job in the MuJoCo quadrotor (see `hrgl-bench transfer`)")
    group.add_argument("--video", action="store_true",
                       help="then render one MuJoCo rollout per (suite, method) into OUT/videos/")
    add_transfer_arguments(group, standalone=False)


def run_after_benchmark(args: argparse.Namespace, out_stream: TextIO | None = None,
                        err: TextIO | None = None) -> int:
    """What ``run --transfer`` / ``run --video`` do once every job is complete; returns an exit status."""
    out_stream, err = out_stream or sys.stdout, err or sys.stderr
    options = options_from_args(args, video=args.video)
    if args.transfer:
        return transfer_command(options, out_stream, err)
    from hrgl_bench.storage import CheckpointError

    try:
        render_run_videos(options, err)
    except (TransferError, CheckpointError, FileNotFoundError) as exc:
        print(f"hrgl-bench run --video: {exc}", file=err)
        return EXIT_USAGE
    return EXIT_OK

