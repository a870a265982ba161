"""The transfer evaluation end to end: check the options, find the run directory and its jobs, play every unit,
build and write the tables (and the showcase videos)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from hrgl_bench.analysis.report import STATISTIC
from hrgl_bench.envs.quadrotor.disturbances import VARIANTS
from hrgl_bench.runner.profiles import check_profile
from hrgl_bench.runner.run import default_out
from hrgl_bench.runner.suites import SuiteError, UnknownNameError, load_suites
from hrgl_bench.seeding import EVAL_SEED_BASE
from hrgl_bench.transfer.evaluate import UnitResult, evaluate_units, plan_units
from hrgl_bench.transfer.jobs import SuiteJobs, load_suite_jobs
from hrgl_bench.transfer.merge import check_paired, kept_results, merged_axes, read_earlier, with_results_only
from hrgl_bench.transfer.render import McapSettings, RolloutReport, VideoSettings, render_showcases
from hrgl_bench.transfer.tables import (
    SuiteTables,
    build_tables,
    goal_line,
    job_metrics,
    robustness_markdown,
    transfer_markdown,
    write_outputs,
)
from hrgl_bench.transfer.terms import DEFAULT_EPISODES, MODES, TransferError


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
    mcap_images: bool = False
    """Chase-camera frames in the MCAP logs (``--mcap-images``)."""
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
    """``--run``, else the run directory ``hrgl-bench run`` uses for these suites and profile."""
    try:
        check_profile(options.profile)
        suites = load_suites(list(options.suites), list(options.suite_dirs) if options.suite_dirs else None)
    except (SuiteError, UnknownNameError, ValueError) as exc:
        raise TransferError(str(exc)) from None
    return Path(options.out) if options.out is not None else default_out(suites, options.profile)


def check_options(options: TransferOptions) -> None:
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
    settings = {"run": str(out), "episodes": options.episodes, "modes": list(options.modes),
                "variants": list(options.variants), "eval_seed_base": EVAL_SEED_BASE,
                "subgoal_flight": "route", "statistic": STATISTIC}
    added = _earlier_rows(out, suites, options, settings, err)  # checked before any flight: it may refuse
    print(f"hrgl-bench transfer: {len(units)} evaluations of {options.episodes} episodes, {options.workers} "
          f"workers, run {out}", file=err, flush=True)
    results = evaluate_units(units, options.workers, err)
    modes, variants, table_suites = options.modes, options.variants, suites
    if added is not None:
        results = added.kept + results
        modes, variants, table_suites = added.modes, added.variants, with_results_only(added.suites, results)
        settings.update(modes=list(modes), variants=list(variants))
    by_suite = {s.name: s for s in table_suites}
    metrics = {r.unit.key: job_metrics(r.records, by_suite[r.unit.job.suite].milestone,
                                       by_suite[r.unit.job.suite].max_steps) for r in results}
    tables = build_tables(metrics, table_suites, modes, variants)
    files = write_outputs(out, tables, results, settings)
    videos = _showcases(out, suites, options, err) if options.video or options.mcap else []
    return TransferReport(out, tuple(tables), tuple(results), tuple(files), tuple(videos))


@dataclass(frozen=True)
class EarlierRows:
    """The earlier transfer's results this one adds to, and the suites, modes and variants of the merged tables."""

    kept: list[UnitResult]
    suites: list[SuiteJobs]
    modes: tuple[str, ...]
    variants: tuple[str, ...]


def _earlier_rows(out: Path, suites: list[SuiteJobs], options: TransferOptions, settings: dict,
                  err: TextIO) -> EarlierRows | None:
    """What the run's earlier transfer keeps: the units of every method not evaluated now (None if nothing)."""
    earlier = read_earlier(out)
    if earlier is None:
        return None
    everything = load_suite_jobs(out, list(dict.fromkeys([*options.suites, *earlier.suites])))
    kept, gone = kept_results(earlier, everything, {(s.name, j.method) for s in suites for j in s.jobs})
    for job_id in gone:
        print(f"hrgl-bench transfer: dropping the earlier result of {job_id}: the run no longer holds it complete",
              file=err)
    if not kept:
        return None
    check_paired(earlier, settings)
    names = sorted({f"{r.unit.job.suite}/{r.unit.job.method}" for r in kept})
    print(f"hrgl-bench transfer: adding to the earlier results in {earlier.path} ({', '.join(names)} kept)",
          file=err)
    modes, variants = merged_axes(earlier, options.modes, options.variants)
    return EarlierRows(kept, everything, modes, variants)


def _showcases(out: Path, suites: list[SuiteJobs], options: TransferOptions, err: TextIO) -> list[RolloutReport]:
    return render_showcases(out, suites, options.video_settings, video=options.video, mcap=options.mcap,
                            workers=options.workers, err=err, mcap_settings=McapSettings(images=options.mcap_images))


def render_run_videos(options: TransferOptions, err: TextIO | None = None) -> list[RolloutReport]:
    """Only the showcase rollouts (``run --video`` without ``--transfer``)."""
    err = err or sys.stderr
    check_options(options)
    out = resolve_run_dir(options)
    return _showcases(out, load_suite_jobs(out, options.suites, options.methods), options, err)


def print_tables(report: TransferReport, stream: TextIO) -> None:
    for table in report.tables:
        print(transfer_markdown(table), file=stream)
        print(goal_line(table) + "\n", file=stream)
        print(robustness_markdown(table), file=stream)
