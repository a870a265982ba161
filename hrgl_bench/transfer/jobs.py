"""The jobs a transfer evaluation flies: every complete job of a run directory's suites, with its evaluation task
and checkpoint; and the names every transfer module shares (modes, the two simulators, the nominal variant)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hrgl_bench.agents.external import method_spec
from hrgl_bench.analysis.runs import load_run
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.experiment.job import task_from_dict
from hrgl_bench.runner import results as res
from hrgl_bench.transfer.terms import TransferError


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
    params: dict = field(default_factory=dict)
    """The method's parameters in its suite (what a method from outside the package is built with)."""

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
    try:
        run = load_run(Path(out), list(suites))
    except FileNotFoundError as exc:
        raise TransferError(str(exc)) from None
    chosen = []
    for name in suites:
        if name not in run.suites:
            raise TransferError(f"{out} holds no results for suite '{name}' (it has: "
                                f"{', '.join(run.manifest.get('suites', [])) or 'none'}); run `hrgl-bench run "
                                f"--suite {name}` first, or pass --run")
        chosen.append(_suite_jobs(out, run.suites[name], methods))
    return chosen


def _suite_jobs(out: Path, results: res.SuiteResults, methods: Sequence[str] | None) -> SuiteJobs:
    name, meta = results.name, results.meta
    labels = {m["name"]: m.get("label", m["name"]) for m in meta.get("methods", [])}
    if methods is not None:
        unknown = [m for m in methods if m not in labels]
        if unknown:
            raise TransferError(f"unknown method '{unknown[0]}' for suite '{name}' (it has: {', '.join(labels)})")
    jobs = [_transfer_job(name, record, labels) for record in results.jobs
            if methods is None or record.method in methods]
    if not jobs:
        raise TransferError(f"no complete jobs of suite '{name}'"
                            f"{' for ' + ', '.join(methods) if methods else ''} in {out}")
    return SuiteJobs(name, float(meta["milestone"]), int(meta["max_steps"]), tuple(jobs),
                     {m: labels[m] for m in labels if any(j.method == m for j in jobs)}, tuple(results.incomplete))


def _transfer_job(suite: str, record: res.JobRecord, labels: dict[str, str]) -> TransferJob:
    job = record.config["job"]
    task = task_from_dict(job["eval_task"] or job["task"])
    checkpoint = record.root / res.CHECKPOINT
    learned = method_spec(job["base"]).learns  # loads a method from outside the package (run --method) again
    if learned and not checkpoint.exists():
        raise TransferError(f"{record.root}: complete job without {res.CHECKPOINT}")
    return TransferJob(suite, record.method, labels.get(record.method, record.method), job["base"],
                       int(job["seed"]), task, checkpoint if learned else None, dict(job.get("params") or {}))
