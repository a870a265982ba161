"""The per-suite tables of a run, as data: per method and metric the interquartile mean over seeds with its 95%
stratified-bootstrap confidence interval (:mod:`hrgl_bench.analysis.stats`). The report writes them
(:mod:`hrgl_bench.analysis.report`) and the plots draw from them (:mod:`hrgl_bench.analysis.plots`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hrgl_bench.analysis.runs import JobRecord, RunResults, SuiteResults
from hrgl_bench.analysis.stats import TRIM, Interval, bootstrap_interval, iqm
from hrgl_bench.cpu_kernels import MachineRecord
from hrgl_bench.envs.task import milestone_key
from hrgl_bench.experiment.evaluate import arrival_key

CLASSICAL = ("greedy", "boustrophedon")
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

    @property
    def milestone(self) -> float:
        return float(self.meta["milestone"])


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
                      job_setups(suite.jobs))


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
    classical = [r for r in rows if r.base in CLASSICAL and r.seeds]
    if classical:
        best = max(classical, key=lambda r: r.metrics["coverage"].interval.point)
        best.ceiling = True


def build_tables(run: RunResults) -> list[SuiteTable]:
    profile = str(run.manifest.get("profile", "?"))
    return [build_table(s, profile) for s in run.suites.values()]
