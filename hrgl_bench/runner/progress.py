"""Progress of a run: a live rich display per job and overall with an ETA, or plain log lines (``--quiet``).

The ETA counts work in environment steps: a learned job weighs its training budget, a reference job
(no training) weighs its final-evaluation episodes' steps, and each suite's shared low level, where the run still
has to pretrain it, its pretraining steps (once: the first hierarchical job trains it, the others wait and load
it). Running jobs report their env steps at every learning-curve point and as the low level pretrains, so the
estimate is the elapsed time scaled by remaining over finished work.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from rich.console import Console
from rich.live import Live
from rich.markup import escape
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from hrgl_bench.agents.external import method_spec
from hrgl_bench.agents.factory import method_config
from hrgl_bench.agents.hierarchy.pretrain import pretrain_key
from hrgl_bench.agents.registry import HIERARCHICAL
from hrgl_bench.experiment.job import pretrained_dir, starts_from_pretrained
from hrgl_bench.runner.executor import Event, JobFinished, JobProgress, JobStarted, JobTask

PRETRAINING = "pretraining"

PACE_ENV_STEPS_PER_S = 330.0
"""Work (env steps, as :func:`job_work` counts them) one worker gets through per second, measured: the main job
(Urban quick, 35 jobs: 395,000 env steps of training, final episodes and the shared pretraining) took 9 min 55 s
with 2 workers on the project's 2-core machine (README, "The main result"); Mahan quick, 2 seeds, took 13 min 43 s
with 1 worker for 225,000 (273 per second). What ``run`` prints before it starts, the live ETA takes over."""


def job_work(task: JobTask) -> float:
    """Work units of a job, in env steps."""
    spec = task.spec
    episode_steps = spec.task.max_episode_steps
    final = spec.final_episodes * episode_steps
    return float(spec.train.total_env_steps + final if method_spec(spec.base).learns else final)


def pretraining_work(tasks: dict[str, JobTask]) -> tuple[dict[str, str], dict[str, int]]:
    """Which shared low level each job starts from (job id -> cache key), and the env steps of those the run has
    yet to pretrain (key -> steps; one already in the run's cache costs nothing)."""
    key_of, steps = {}, {}
    for job_id, task in tasks.items():
        spec = task.spec
        if spec.base not in HIERARCHICAL:
            continue
        config = method_config(spec.base, spec.params, spec.seed, prefix=f"methods.{spec.method}")
        if not starts_from_pretrained(spec, config):
            continue
        key = key_of[job_id] = pretrain_key(spec.task, config)
        if not (pretrained_dir(Path(task.job_dir)) / f"low-{key}.pt").is_file():
            steps[key] = config.pretrain_low_steps
    return key_of, steps


def format_duration(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "--:--"
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes:02d}:{secs:02d}"


@dataclass
class RunTracker:
    """Counts and the ETA, shared by both displays."""

    tasks: dict[str, JobTask]
    skipped: int = 0
    start: float = field(default_factory=time.perf_counter)
    done: dict[str, str] = field(default_factory=dict)
    progress: dict[str, float] = field(default_factory=dict)
    """Fraction of each running job's training done."""
    pretrain_of: dict[str, str] = field(init=False)
    """Job id -> the key of the shared low level it starts from."""
    pretrain_steps: dict[str, int] = field(init=False)
    """Key -> pretraining env steps of the shared low levels this run trains."""
    pretrained: dict[str, int] = field(default_factory=dict)
    """Key -> pretraining env steps done so far."""

    def __post_init__(self) -> None:
        self.pretrain_of, self.pretrain_steps = pretraining_work(self.tasks)

    @property
    def total_work(self) -> float:
        return sum(job_work(t) for t in self.tasks.values()) + sum(self.pretrain_steps.values())

    def finished_work(self) -> float:
        finished = sum(job_work(self.tasks[j]) for j in self.done)
        running = sum(job_work(self.tasks[j]) * f for j, f in self.progress.items() if j not in self.done)
        pretrained = sum(min(done, self.pretrain_steps.get(key, 0)) for key, done in self.pretrained.items())
        return finished + running + pretrained

    def eta(self) -> float:
        work = self.finished_work()
        if work <= 0:
            return float("nan")
        elapsed = time.perf_counter() - self.start
        return elapsed * max(0.0, self.total_work - work) / work

    def estimate(self, workers: int) -> float:
        """Seconds the run should take with ``workers`` parallel jobs, told before it starts
        (:data:`PACE_ENV_STEPS_PER_S`)."""
        return self.total_work / (PACE_ENV_STEPS_PER_S * max(1, min(workers, len(self.tasks) or 1)))

    def count(self, status: str) -> int:
        return sum(1 for s in self.done.values() if s == status)

    def summary(self) -> str:
        skipped = f", {self.skipped} skipped as complete" if self.skipped else ""
        return (f"{len(self.done)}/{len(self.tasks)} jobs done ({self.count('failed')} failed{skipped}), elapsed "
                f"{format_duration(time.perf_counter() - self.start)}")

    def on_event(self, event: Event) -> None:
        if isinstance(event, JobProgress) and event.phase == PRETRAINING:
            key = self.pretrain_of.get(event.job_id)
            if key is not None:
                self.pretrained[key] = max(self.pretrained.get(key, 0), event.env_steps)
        elif isinstance(event, JobProgress) and event.total_env_steps > 0:
            self.progress[event.job_id] = min(1.0, event.env_steps / event.total_env_steps)
            self._pretrained(event.job_id)
        elif isinstance(event, JobFinished):
            self.done[event.result.job_id] = event.result.status
            self.progress.pop(event.result.job_id, None)
            self._pretrained(event.result.job_id)

    def _pretrained(self, job_id: str) -> None:
        """A job that trains or finishes has its shared low level: pretrained in full, whoever trained it."""
        key = self.pretrain_of.get(job_id)
        if key is not None and key in self.pretrain_steps:
            self.pretrained[key] = self.pretrain_steps[key]


def pretraining_text(event: JobProgress) -> str:
    """What a job is doing while its suite's shared low level pretrains."""
    if event.env_steps == 0:
        return "shared low level: pretraining it, or waiting for the job that does (once per suite)"
    return f"pretraining the shared low level {event.env_steps}/{event.total_env_steps} steps"


def finished_line(event: JobFinished, tracker: RunTracker) -> str:
    r = event.result
    if r.status == "complete":
        cov = r.final.get("coverage", float("nan"))
        detail = f"coverage {cov:.1%} in {r.wall_time:.1f} s"
    else:
        detail = f"{r.status.upper()}: {r.message.splitlines()[0] if r.message else ''}"
    return f"[{len(tracker.done)}/{len(tracker.tasks)}] {r.job_id}: {detail}"


class LogDisplay:
    """One line per job start and finish, with the overall count and ETA: for logs and CI."""

    def __init__(self, tracker: RunTracker, stream: TextIO | None = None):
        self.tracker = tracker
        self.stream = stream or sys.stderr

    def __enter__(self) -> LogDisplay:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def _print(self, text: str) -> None:
        print(f"{time.strftime('%H:%M:%S')} {text}", file=self.stream, flush=True)

    def on_event(self, event: Event) -> None:
        self.tracker.on_event(event)
        if isinstance(event, JobStarted):
            self._print(f"start {event.job_id} ({event.where})")
        elif isinstance(event, JobProgress) and event.phase == PRETRAINING and self._worth_a_line(event):
            self._print(f"{event.job_id}: {pretraining_text(event)}; ETA {format_duration(self.tracker.eta())}")
        elif isinstance(event, JobFinished):
            self._print(f"{finished_line(event, self.tracker)}; ETA {format_duration(self.tracker.eta())}")

    def message(self, text: str) -> None:
        self._print(text)

    @staticmethod
    def _worth_a_line(event: JobProgress) -> bool:
        # Log lines at the start and at every quarter, not at each of the pretraining's reports.
        quarter = max(1, event.total_env_steps // 4)
        return event.env_steps == 0 or event.env_steps % quarter < max(1, event.total_env_steps // 40)


class LiveDisplay:
    """A rich live panel: one bar per running job (env steps, last coverage) and an overall bar with ETA."""

    def __init__(self, tracker: RunTracker, console: Console | None = None):
        self.tracker = tracker
        self.console = console or Console(stderr=True)
        self.progress = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                                 TimeElapsedColumn(), console=self.console)
        self.overall: TaskID = self.progress.add_task("overall", total=len(tracker.tasks), info="")
        self.rows: dict[str, TaskID] = {}
        self.live = Live(self.progress, console=self.console, refresh_per_second=4, transient=False)

    def __enter__(self) -> LiveDisplay:
        self.live.__enter__()
        self._refresh_overall()
        return self

    def __exit__(self, *exc) -> None:
        self._refresh_overall()
        self.live.__exit__(*exc)

    def _refresh_overall(self) -> None:
        t = self.tracker
        self.progress.update(self.overall, completed=len(t.done),
                             info=f"{t.count('failed')} failed  ETA {format_duration(t.eta())}")

    def on_event(self, event: Event) -> None:
        self.tracker.on_event(event)
        if isinstance(event, JobStarted):
            total = max(1, self.tracker.tasks[event.job_id].spec.train.total_env_steps)
            self.rows[event.job_id] = self.progress.add_task(event.job_id, total=total, info="starting")
        elif isinstance(event, JobProgress) and event.job_id in self.rows and event.phase == PRETRAINING:
            self.progress.update(self.rows[event.job_id], total=max(1, event.total_env_steps),
                                 completed=event.env_steps, info=pretraining_text(event))
        elif isinstance(event, JobProgress) and event.job_id in self.rows:
            cov = event.metrics.get("coverage", float("nan"))
            self.progress.update(self.rows[event.job_id], total=max(1, event.total_env_steps),
                                 completed=event.env_steps,
                                 info=f"{event.env_steps}/{event.total_env_steps} steps  coverage {cov:.1%}")
        elif isinstance(event, JobFinished):
            row = self.rows.pop(event.result.job_id, None)
            if row is not None:
                self.progress.remove_task(row)
            style = "green" if event.result.status == "complete" else "red"
            self.console.print(f"[{style}]{escape(finished_line(event, self.tracker))}[/{style}]",
                               highlight=False)
        self._refresh_overall()

    def message(self, text: str) -> None:
        self.console.print(text, highlight=False, markup=False)


def make_display(tracker: RunTracker, quiet: bool, stream: TextIO | None = None) -> LogDisplay | LiveDisplay:
    """The live display on a terminal; log lines with ``--quiet`` or when the stream is not a terminal."""
    stream = stream or sys.stderr
    if quiet or not stream.isatty():
        return LogDisplay(tracker, stream)
    return LiveDisplay(tracker, Console(file=stream))
