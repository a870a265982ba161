"""``hrgl-bench run``: plan the jobs of some suites, skip the complete ones, run the rest, report.

Exit status: 0 when every job is complete, 1 when any job failed, 2 for a bad suite, option or an
incompatible output directory, 3 when the output directory cannot be written (full disk, read-only),
130 when interrupted (SIGINT or SIGTERM). Finished jobs are never lost: each is complete on disk the
moment its marker is written, and a rerun with ``--resume`` runs only what is missing.
"""

from __future__ import annotations

import dataclasses
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from hrgl_bench.agents.external import method_spec
from hrgl_bench.analysis.report import table_markdown, write_report
from hrgl_bench.compute import resolve_device
from hrgl_bench.exit_codes import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_OUTPUT, EXIT_USAGE
from hrgl_bench.runner import results as res
from hrgl_bench.runner.executor import DEFAULT_JOB_FUNCTION, Executor, JobFinished, JobTask, make_executor
from hrgl_bench.runner.profiles import DEFAULT_PROFILE, check_profile
from hrgl_bench.runner.progress import RunTracker, format_duration, make_display
from hrgl_bench.runner.suites import (
    Suite,
    SuiteError,
    UnknownNameError,
    load_suites,
    select_methods,
    with_external_methods,
)


@dataclass(frozen=True)
class RunOptions:
    suites: tuple[str, ...]
    methods: tuple[str, ...] | None = None
    seeds: int | None = None
    profile: str = DEFAULT_PROFILE
    workers: int = 2
    out: Path | None = None
    resume: bool = False
    executor: str = "local"
    quiet: bool = False
    threads: int = 1
    device: str = "auto"
    """torch device of the learners: auto (a CUDA GPU where torch sees one), cpu or cuda."""
    plots: bool = True
    extra_methods: tuple[str, ...] = ()
    """``--method [NAME=]TARGET`` values: classes from outside the package added to every suite of the run."""
    job_function: str = DEFAULT_JOB_FUNCTION
    suite_dirs: tuple[Path, ...] | None = None


def default_out(suites: list[Suite], profile: str) -> Path:
    """``runs/<suites>-<profile>``: the same command finds its own directory again with --resume."""
    return Path("runs") / f"{'+'.join(s.name for s in suites)}-{profile}"


def _cost(task: JobTask) -> float:
    spec = task.spec
    learned = method_spec(spec.base).learns
    return (spec.train.total_env_steps if learned else 0) + spec.final_episodes


@dataclass
class Plan:
    todo: list[JobTask]
    skipped: list[str]


def plan_jobs(suites: list[Suite], options: RunOptions, out: Path, origin: dict) -> Plan:
    """Every job of the run, minus the complete ones; refuses a directory holding other configurations."""
    chosen = select_methods(suites, list(options.methods) if options.methods else None)
    todo, skipped = [], []
    for suite in suites:
        for spec in suite.jobs(options.profile, chosen[suite.name], options.seeds):
            paths = res.JobPaths.of(out, spec)
            state, _ = res.job_state(paths, spec)
            if state is res.JobState.COMPLETE:
                skipped.append(spec.job_id)
                continue
            todo.append(JobTask(spec, str(paths.root.resolve()), origin, options.job_function, options.threads,
                                resolve_device(options.device)))
    # Longest first, so the last jobs to finish are short ones and the workers stay busy to the end.
    todo.sort(key=_cost, reverse=True)
    return Plan(todo, skipped)


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """``kill PID`` stops a run as cleanly as Ctrl-C: workers killed, finished jobs kept.

    SIGINT gets Python's default handler too: a process started in the background by a non-interactive shell
    inherits SIGINT ignored, and Python then never raises KeyboardInterrupt, so Ctrl-C (or ``kill -INT``)
    would silently be lost."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
        previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def _fail(message: str, code: int, err: TextIO) -> int:
    print(f"hrgl-bench run: {message}", file=err)
    return code


def run_benchmark(options: RunOptions, out_stream: TextIO | None = None, err_stream: TextIO | None = None,
                  executor: Executor | None = None) -> int:
    """The whole ``run`` command; returns its exit status."""
    out_stream = out_stream or sys.stdout
    err = err_stream or sys.stderr
    try:
        check_profile(options.profile)
        suites = load_suites(list(options.suites), list(options.suite_dirs) if options.suite_dirs else None)
        suites, added = with_external_methods(suites, options.extra_methods)
        if options.methods and added:  # --methods picks among the suites' own; a --method is always run
            options = dataclasses.replace(options, methods=(*options.methods, *added))
        if options.workers < 0:
            raise ValueError(f"--workers must be >= 0, got {options.workers}")
        resolve_device(options.device)  # a bad or unavailable device fails before any job starts
        if options.threads < 1:
            raise ValueError(f"--threads must be >= 1, got {options.threads}")
    except (SuiteError, UnknownNameError, ValueError) as exc:
        return _fail(str(exc), EXIT_USAGE, err)
    out = Path(options.out) if options.out else default_out(suites, options.profile)
    lock = res.RunLock(out)
    try:
        lock.acquire()
    except res.IncompatibleRunError as exc:
        return _fail(str(exc), EXIT_USAGE, err)
    except (res.OutputError, OSError) as exc:
        return _fail(str(exc), EXIT_OUTPUT, err)
    try:
        return _locked_run(options, suites, out, out_stream, err, executor)
    finally:
        lock.release()


def _locked_run(options: RunOptions, suites: list[Suite], out: Path, out_stream: TextIO, err: TextIO,
                executor: Executor | None) -> int:
    origin = res.provenance()
    try:
        manifest = res.check_run_dir(out, resume=options.resume, profile=options.profile, origin=origin)
        plan = plan_jobs(suites, options, out, origin)
        res.write_manifest(out, manifest, [s.name for s in suites], origin)
        for suite in suites:
            res.write_suite_metadata(out, suite.name, suite.metadata())
    except (res.IncompatibleRunError, UnknownNameError, ValueError) as exc:
        return _fail(str(exc), EXIT_USAGE, err)
    except res.OutputError as exc:
        return _fail(str(exc), EXIT_OUTPUT, err)
    return _execute(options, suites, out, plan, out_stream, err, executor)


def _execute(options: RunOptions, suites: list[Suite], out: Path, plan: Plan, out_stream: TextIO, err: TextIO,
             executor: Executor | None) -> int:
    tracker = RunTracker({t.job_id: t for t in plan.todo}, skipped=len(plan.skipped))
    display = make_display(tracker, options.quiet, err)
    write_problem: str | None = None
    try:
        runner = executor or make_executor(options.executor, options.workers, options.threads)
    except (RuntimeError, ValueError) as exc:
        return _fail(str(exc), EXIT_USAGE, err)
    workers = max(1, options.workers)
    print(f"hrgl-bench run: {len(plan.todo)} jobs to run, {len(plan.skipped)} already complete, output {out}; "
          f"about {format_duration(tracker.estimate(workers))} with {workers} worker{'s' if workers > 1 else ''} "
          f"(at the main job's pace on 2 cores; the ETA follows the run)", file=err, flush=True)
    try:
        with _sigterm_as_interrupt(), display:
            events = runner.run(plan.todo)
            try:
                for event in events:
                    display.on_event(event)
                    if isinstance(event, JobFinished) and event.result.status == "unwritable" and not write_problem:
                        write_problem = event.result.message
                        runner.stop_submitting()
                        display.message(f"cannot write results ({write_problem}); starting no further jobs")
            finally:
                events.close()
    except KeyboardInterrupt:
        done = tracker.count("complete") + len(plan.skipped)
        total = len(plan.todo) + len(plan.skipped)
        print(f"\nhrgl-bench run: interrupted; {done} of {total} jobs are complete in {out} and kept. Rerun the "
              "same command with --resume to run only the missing ones.", file=err, flush=True)
        return EXIT_INTERRUPTED
    except RuntimeError as exc:
        return _fail(str(exc), EXIT_USAGE, err)
    print(f"hrgl-bench run: {tracker.summary()}", file=err, flush=True)
    if write_problem:
        done = tracker.count("complete") + len(plan.skipped)
        return _fail(f"cannot write to the output directory: {write_problem}. The {done} jobs finished before "
                     f"are complete on disk in {out}; free space or fix permissions, then rerun with --resume.",
                     EXIT_OUTPUT, err)
    code = _report(options, suites, out, out_stream, err)
    failed = [j for j, s in tracker.done.items() if s != "complete"]
    if failed:
        return _fail(f"{len(failed)} job(s) failed: {', '.join(sorted(failed))}; each failed job's traceback is in "
                     f"its directory's error.json", EXIT_FAILED, err)
    return code


def _report(options: RunOptions, suites: list[Suite], out: Path, out_stream: TextIO, err: TextIO) -> int:
    try:
        report = write_report(out, plots=options.plots)
    except res.OutputError as exc:
        return _fail(f"{exc}; the finished jobs are complete on disk in {out}, and `hrgl-bench report {out}` "
                     "rebuilds the tables once it can write", EXIT_OUTPUT, err)
    names = {s.name for s in suites}
    for table in report.tables:
        if table.suite in names:
            print(table_markdown(table), file=out_stream)
    where = f"{out / 'report'} and {out / 'plots'}" if options.plots else f"{out / 'report'}"
    print(f"hrgl-bench run: tables {'and plots ' if options.plots else ''}in {where}", file=err)
    return EXIT_OK
