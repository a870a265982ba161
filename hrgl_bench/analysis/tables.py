"""The per-suite tables of a run, as data: per method and metric the interquartile mean over seeds with its 95%
stratified-bootstrap confidence interval (:mod:`hrgl_bench.analysis.stats`). The report writes them
(:mod:`hrgl_bench.analysis.report`) and the plots draw from them (:mod:`hrgl_bench.analysis.plots`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hrgl_bench.agents.hierarchy.diagnostics import DISTANCE_BANDS, band_key, band_title
from hrgl_bench.agents.registry import CEILINGS
from hrgl_bench.analysis.runs import JobRecord, RunResults, SuiteResults
from hrgl_bench.analysis.stats import TRIM, Interval, bootstrap_interval, iqm
from hrgl_bench.envs.task import milestone_key
from hrgl_bench.experiment.evaluate import arrival_key
from hrgl_bench.machine import MachineRecord

MIN_TRIMMED_RUNS = int(np.ceil(1 / TRIM))
"""Seeds the interquartile mean needs before it trims a run from each end (4: floor(0.25 n) >= 1)."""


@dataclass(frozen=True)
class Metric:
    key: str
    title: str
    """Column title of the final-evaluation table."""
    curve_title: str
    """Axis title of the learning curve."""
    percent: bool


def suite_metrics(milestone: float) -> list[Metric]:
    return [Metric("coverage", "Final coverage", "coverage rate", True),
            Metric("landed", "Landed", "landing rate", True),
            Metric("crashed", "Crashed", "crash rate", True),
            Metric(arrival_key(milestone), f"Arrival at {milestone:.0%}", f"arrival rate at {milestone:.0%}", True),
            Metric(milestone_key(milestone), f"Steps to {milestone:.0%}", f"steps to {milestone:.0%}", False)]


DIAGNOSTICS: tuple[Metric, ...] = (
    Metric("diag_psi_accuracy", "ψ acc.", "ψ balanced accuracy against BFS ≤ k", True),
    Metric("diag_loss_td", "L_TD", "high-level TD loss", False),
    Metric("diag_loss_adj", "L_adj", "adjacency loss under softmax(Q/T)", False),
    Metric("diag_loss_lm", "L_lm", "landmark loss under softmax(Q/T)", False),
    Metric("diag_subgoal_distance", "Subgoal dist.", "chosen subgoal's BFS distance (steps)", False),
    Metric("diag_option_length", "Option len.", "option length (low-level steps)", False),
    Metric("diag_arrival", "Arrival", "low level's arrival rate at its subgoal", True),
    # The arrival rate in every band but the farthest (where options that end at k never arrive), then the share
    # of subgoals in the two far bands: how often the high level asks for more than one option can fly.
    *(Metric(band_key(b), f"Arr. {band_title(b)}", f"arrival rate, subgoals {band_title(b)} steps away", True)
      for b in DISTANCE_BANDS[:-1]),
    *(Metric(band_key(b, "share"), f"Share {band_title(b)}", f"share of subgoals {band_title(b)} steps away", True)
      for b in DISTANCE_BANDS[2:]),
    Metric("diag_goal_density", "Goal density", "dynamic goal block's uncovered-target density", True),
    Metric("diag_goal_distance", "Goal dist.", "dynamic goal's BFS distance (steps)", False),
    Metric("diag_landmark_hops", "Hops", "landmark path hops to the dynamic goal", False),
)
"""The mechanism diagnostics of the hierarchical jobs (:mod:`hrgl_bench.agents.hierarchy.diagnostics`) that the
report tabulates and plots, in the order a reader checks them: psi, the losses, the subgoals and the low level's
arrival, HRGL's goal and plan."""


@dataclass
class MetricSummary:
    interval: Interval
    mean: float
    values: list[float]

    def as_dict(self) -> dict[str, Any]:
        i = self.interval
        return {"iqm": i.point, "ci_low": i.low, "ci_high": i.high, "mean": self.mean, "values": self.values}


@dataclass
class MethodRow:
    name: str
    label: str
    base: str
    role: str
    seeds: list[int]
    metrics: dict[str, MetricSummary]
    ceiling: bool = False


@dataclass
class SuiteTable:
    suite: str
    meta: dict[str, Any]
    profile: str
    metrics: list[Metric]
    rows: list[MethodRow]
    incomplete: list[str] = field(default_factory=list)
    budget: dict[str, Any] = field(default_factory=dict)
    setups: list[str] = field(default_factory=list)
    """One line per distinct set-up the jobs ran on (:meth:`MachineRecord.setup_key`): more than one means the
    table mixes numbers that may differ by set-up alone."""
    diagnostics: DiagnosticsTable | None = None
    """The hierarchical methods' mechanism diagnostics in the final episodes (None: no job has any)."""

    @property
    def milestone(self) -> float:
        return float(self.meta["milestone"])


@dataclass
class DiagnosticsTable:
    """Per hierarchical method, each diagnostic of :data:`DIAGNOSTICS` that some job measured: the IQM over the
    seeds that measured it (a seed whose psi never trained has no psi accuracy) with its 95% interval."""

    metrics: list[Metric]
    rows: list[MethodRow]


def build_diagnostics(suite: SuiteResults) -> DiagnosticsTable | None:
    """The suite's diagnostics table from its jobs' ``final.json`` ``diagnostics``, or None when no job has any."""
    by_method: dict[str, list[JobRecord]] = {}
    for job in suite.jobs:
        if job.final.get("diagnostics"):
            by_method.setdefault(job.method, []).append(job)
    if not by_method:
        return None

    def measured(jobs: list[JobRecord], key: str) -> list[float]:
        values = (j.final["diagnostics"].get(key, math.nan) for j in jobs)
        return [float(v) for v in values if v is not None and math.isfinite(v)]

    metrics = [m for m in DIAGNOSTICS if any(measured(jobs, m.key) for jobs in by_method.values())]
    rows = []
    for meta in suite.meta["methods"]:
        jobs = sorted(by_method.get(meta["name"], []), key=lambda j: j.seed)
        if jobs:
            summaries = {m.key: _summary(measured(jobs, m.key), seed=index) for index, m in enumerate(metrics)}
            rows.append(MethodRow(meta["name"], meta["label"], meta["base"], meta["role"], [j.seed for j in jobs],
                                  summaries))
    return DiagnosticsTable(metrics, rows)


def _summary(values: list[float], seed: int) -> MetricSummary:
    arr = np.asarray(values, dtype=np.float64)
    interval = bootstrap_interval(arr, iqm, seed=seed) if len(arr) else Interval(math.nan, math.nan, math.nan, 0)
    return MetricSummary(interval, float(arr.mean()) if len(arr) else math.nan, [float(v) for v in arr])


def build_table(suite: SuiteResults, profile: str) -> SuiteTable:
    metrics = suite_metrics(float(suite.meta["milestone"]))
    by_method: dict[str, list[JobRecord]] = {}
    for job in suite.jobs:
        by_method.setdefault(job.method, []).append(job)
    ordered = sorted(suite.meta["methods"], key=lambda m: m["role"] != "method")
    rows = []
    for m in ordered:
        jobs = sorted(by_method.get(m["name"], []), key=lambda j: j.seed)
        # A method with only failed jobs keeps its row (n/a), one never run into this directory has none.
        if not jobs and not any(path.split("/")[1] == m["name"] for path in suite.incomplete):
            continue
        summaries = {metric.key: _summary([j.final["final"][metric.key] for j in jobs], seed=index)
                     for index, metric in enumerate(metrics)}
        rows.append(MethodRow(m["name"], m["label"], m["base"], m["role"], [j.seed for j in jobs], summaries))
    _mark_ceiling(rows)
    budget = suite.jobs[0].config["job"]["train"] | {"final_episodes": suite.jobs[0].config["job"]["final_episodes"]} \
        if suite.jobs else {}
    pretrained = {int(j.final["pretrained_low"]["env_steps"]) for j in suite.jobs if j.final.get("pretrained_low")}
    if pretrained:
        budget["pretrained_low_steps"] = max(pretrained)
    return SuiteTable(suite.name, suite.meta, profile, metrics, rows, suite.incomplete, budget,
                      job_setups(suite.jobs), build_diagnostics(suite))


def job_setups(jobs: list[JobRecord]) -> list[str]:
    """The distinct set-ups of ``jobs``, each described once (jobs from before machines were recorded: one line)."""
    described: dict[tuple[str, ...], str] = {}
    for job in jobs:
        record = job.final.get("machine")
        if not record:
            described.setdefault(("unrecorded",), "not recorded (a job from before set-ups were recorded)")
            continue
        machine = MachineRecord(**record)
        described.setdefault(machine.setup_key(), (
            f"{machine.kernels} kernels (torch {machine.torch_capability}, MKL {machine.mkl_cbwr}, numpy "
            f"{machine.numpy_dispatch}), torch {machine.torch}, numpy {machine.numpy}, mujoco {machine.mujoco}, "
            f"python {machine.python}, {machine.device}, on {machine.cpu_model} ({machine.cpu_isa})"))
    return list(described.values())


def separated_pairs(rows: list[MethodRow], key: str = "coverage") -> list[tuple[str, list[str]]]:
    """For each row, the rows whose 95% interval of ``key`` lies wholly below its own: the orderings the table
    can claim (rows with no such row are left out)."""
    ranked = sorted((r for r in rows if r.seeds), key=lambda r: -r.metrics[key].interval.point)
    out = []
    for row in ranked:
        low = row.metrics[key].interval.low
        below = [other.label for other in ranked if other is not row and other.metrics[key].interval.high < low]
        if below:
            out.append((row.label, below))
    return out


def _mark_ceiling(rows: list[MethodRow]) -> None:
    classical = [r for r in rows if r.base in CEILINGS and r.seeds]
    if classical:
        best = max(classical, key=lambda r: r.metrics["coverage"].interval.point)
        best.ceiling = True


def build_tables(run: RunResults) -> list[SuiteTable]:
    profile = str(run.manifest.get("profile", "?"))
    return [build_table(s, profile) for s in run.suites.values()]
