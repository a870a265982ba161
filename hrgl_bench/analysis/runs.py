"""A finished run read back from its directory, for the tables, plots and the transfer study.

Only jobs whose ``COMPLETE`` marker still vouches for every file (:func:`hrgl_bench.storage.changed_files`) are
read; the others are listed as incomplete, with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrgl_bench.storage import MANIFEST, SUITE_FILE, JobPaths, changed_files, read_json, read_manifest


@dataclass
class JobRecord:
    suite: str
    method: str
    seed: int
    config: dict[str, Any]
    final: dict[str, Any]
    curve: list[dict[str, Any]]
    trajectory: list[list[int]]
    root: Path


@dataclass
class SuiteResults:
    name: str
    meta: dict[str, Any]
    jobs: list[JobRecord]
    incomplete: list[str]
    """Job directories without a completion marker (failed, partial or corrupt)."""


@dataclass
class RunResults:
    out: Path
    manifest: dict[str, Any]
    suites: dict[str, SuiteResults]


class CorruptRunFileError(ValueError):
    """A file of a run directory that the report needs but cannot read; the message names it."""


def load_run(out: Path, suites: list[str] | None = None) -> RunResults:
    """Every complete and intact job of the run in ``out`` (all suites, or those named).

    A job whose files changed since its marker was written, or that is unreadable, is left out and listed in
    ``incomplete`` with the reason, as ``--resume`` would rerun it. An unreadable ``suite.json`` raises
    :class:`CorruptRunFileError` naming it."""
    out = Path(out)
    manifest_path = out / MANIFEST
    if not manifest_path.exists():
        raise FileNotFoundError(f"{out} holds no {MANIFEST}: not an hrgl-bench run directory")
    manifest = read_manifest(manifest_path)
    names = suites if suites is not None else manifest.get("suites", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise CorruptRunFileError(f"{manifest_path}: 'suites' is not a list of names")
    results = {}
    for name in names:
        meta_path = out / name / SUITE_FILE
        if not meta_path.exists():
            continue
        meta = _read_suite_meta(meta_path)
        jobs, incomplete = _load_suite_jobs(out / name)
        results[name] = SuiteResults(name, meta, jobs, incomplete)
    return RunResults(out, manifest, results)


def _read_suite_meta(path: Path) -> dict[str, Any]:
    try:
        meta = read_json(path)
    except (OSError, ValueError) as exc:
        raise CorruptRunFileError(f"{path}: unreadable ({' '.join(str(exc).split())})") from None
    methods = meta.get("methods") if isinstance(meta, dict) else None
    if not isinstance(methods, list) or not all(isinstance(m, dict) and isinstance(m.get("name"), str)
                                                for m in methods):
        raise CorruptRunFileError(f"{path}: not a suite record (no list of methods)")
    return meta


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _record_problem(config: Any, final: Any, curve: Any, trajectory: Any) -> str | None:
    """What is structurally wrong with a job's files, for files that pass the hash check but were not written
    by this version (or were written by hand with fresh hashes)."""
    job = config.get("job") if isinstance(config, dict) else None
    if not isinstance(job, dict) or not isinstance(job.get("suite"), str) or not isinstance(job.get("method"), str) \
            or not isinstance(job.get("seed"), int):
        return "config.json has no job suite/method/seed"
    metrics = final.get("final") if isinstance(final, dict) else None
    if not isinstance(metrics, dict) or not all(_is_number(v) for v in metrics.values()):
        return "final.json has no table of numeric metrics under 'final'"
    if not isinstance(curve, list) or not all(isinstance(p, dict) and _is_number(p.get("env_steps"))
                                              and all(_is_number(v) for v in p.values()) for p in curve):
        return "curve.json is not a list of numeric points"
    if not isinstance(trajectory, list) or not all(
            isinstance(rc, list) and len(rc) == 2 and all(isinstance(v, int) for v in rc) for rc in trajectory):
        return "trajectory.json is not a list of [row, col] cells"
    return None


def _load_suite_jobs(suite_dir: Path) -> tuple[list[JobRecord], list[str]]:
    jobs, incomplete = [], []
    for seed_dir in sorted(suite_dir.glob("*/seed*")):
        paths = JobPaths(seed_dir)
        name = str(seed_dir.relative_to(suite_dir.parent))
        if not paths.marker.exists():
            incomplete.append(name)
            continue
        problem = changed_files(paths)
        if problem is not None:
            incomplete.append(f"{name} ({problem})")
            continue
        try:
            config, final = read_json(paths.config), read_json(paths.final)
            curve, trajectory = read_json(paths.curve_json), read_json(paths.trajectory)
        except (OSError, ValueError) as exc:
            incomplete.append(f"{name} (unreadable: {' '.join(str(exc).split())})")
            continue
        problem = _record_problem(config, final, curve, trajectory)
        if problem is not None:
            incomplete.append(f"{name} ({problem})")
            continue
        job = config["job"]
        jobs.append(JobRecord(job["suite"], job["method"], int(job["seed"]), config, final, curve, trajectory,
                              seed_dir))
    jobs.sort(key=lambda j: (j.method, j.seed))
    return jobs, incomplete
