"""The output directory of a run: one directory per job, atomic writes, and the rules of ``--resume``.

Layout::

    OUT/run.json                         manifest: format, package version, git commit, profile, suites
    OUT/<suite>/suite.json               what a report needs to know about the suite (methods, milestone...)
    OUT/<suite>/<method>/seed<S>/
        config.json                      the resolved job (task, parameters, budget), version and commit
        curve.json, curve.csv            learning curve: metrics at regular env-step intervals
        final.json                       final evaluation (and wall time, env steps, gradient updates)
        trajectory.json                  one final episode's path, for the trajectory pictures
        checkpoint.pt                    learned methods only
        error.json                       only when the job raised: the exception and its traceback
        COMPLETE                         written last: the job's fingerprint and a SHA-256 of every file

A job directory is *complete* when its marker exists and every file it lists still has its hash; a
complete job is never rerun. A directory without a valid marker is partial, corrupt or failed, and is
cleared and rerun. A directory whose ``config.json`` describes another job configuration, or a run made
by another package version or profile, is refused with :class:`IncompatibleRunError` instead of mixing
results. Every file is written to a temporary name in its directory, flushed to disk and renamed, so a
kill or a full disk never leaves a half-written file under a final name.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import datetime as dt
import enum
import hashlib
import io
import os
import platform
import shutil
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import Any

try:
    import fcntl  # POSIX: the run lock's flock
except ImportError:  # Windows: RunLock.acquire says so in one line
    fcntl = None

from hrgl_bench import __version__, storage
from hrgl_bench.experiment.job import JobOutcome, JobSpec, task_to_dict
from hrgl_bench.storage import (
    CHECKPOINT,
    MANIFEST,
    RUN_FORMAT,
    RUN_FORMAT_VERSION,
    SUITE_FILE,
    IncompatibleRunError,
    JobPaths,
    OutputError,
    canonical_json,
    changed_files,
    file_sha256,
    first_difference,
    read_manifest,
    write_or_raise,
)

LOCK = ".lock"
"""Held (``flock``) by the run writing into the directory; the OS drops it when that process ends."""


# --- atomic writes: one writer for the whole project (hrgl_bench/storage.py) ---------------------------------

atomic_write_bytes = storage.atomic_write_bytes
atomic_write_text = storage.atomic_write_text
atomic_write_json = storage.atomic_write_json
read_json = storage.read_json


def check_writable(out: Path) -> None:
    """Create ``out`` and write a probe file in it; raises :class:`OutputError` with the reason."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".write-probe.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"cannot write to output directory {out}: {exc.strerror or exc}") from None


# --- provenance and fingerprints ------------------------------------------------------------------------------


@lru_cache(maxsize=1)
def git_commit() -> dict[str, Any]:
    """The checkout's commit and whether it had local changes; empty when not in a git checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    return {"commit": commit, "dirty": bool(status.strip())}


def provenance() -> dict[str, Any]:
    git = git_commit()
    return {"hrgl_bench_version": __version__, "git_commit": git.get("commit"), "git_dirty": git.get("dirty")}


def spec_to_dict(spec: JobSpec) -> dict[str, Any]:
    return {"suite": spec.suite, "method": spec.method, "base": spec.base, "seed": spec.seed,
            "task": task_to_dict(spec.task), "params": spec.params, "train": dataclasses.asdict(spec.train),
            "final_episodes": spec.final_episodes,
            "eval_task": None if spec.eval_task is None else task_to_dict(spec.eval_task)}


def fingerprint(spec: JobSpec) -> str:
    """A hash of everything that determines a job's results."""
    return hashlib.sha256(canonical_json(spec_to_dict(spec)).encode("utf-8")).hexdigest()


# --- one job's directory --------------------------------------------------------------------------------------


class JobState(enum.Enum):
    MISSING = "missing"
    COMPLETE = "complete"
    PARTIAL = "partial"
    CORRUPT = "corrupt"
    FAILED = "failed"


def job_state(paths: JobPaths, spec: JobSpec) -> tuple[JobState, str]:
    """What is on disk for ``spec``; raises IncompatibleRunError if the directory holds another config."""
    if not paths.root.exists():
        return JobState.MISSING, ""
    if paths.config.exists():
        try:
            saved = read_json(paths.config)
        except (OSError, ValueError):
            return JobState.CORRUPT, "config.json is unreadable"
        if saved.get("fingerprint") != fingerprint(spec):
            difference = first_difference(saved.get("job", {}), spec_to_dict(spec))
            raise IncompatibleRunError(
                f"{paths.root} holds a job with another configuration ({difference}); use another --run, "
                "or the same suite files, profile and options as the run that made it")
    if paths.marker.exists():
        return _verify_marker(paths, spec)
    if paths.error.exists():
        return JobState.FAILED, "failed before"
    return JobState.PARTIAL, "no completion marker"


def _verify_marker(paths: JobPaths, spec: JobSpec) -> tuple[JobState, str]:
    problem = changed_files(paths)
    if problem is not None:
        return JobState.CORRUPT, problem
    if read_json(paths.marker).get("fingerprint") != fingerprint(spec):
        return JobState.CORRUPT, "completion marker belongs to another configuration"
    return JobState.COMPLETE, ""


def clear_job(paths: JobPaths) -> None:
    """Remove a partial, corrupt or failed job's files before it reruns."""
    if paths.root.exists():
        shutil.rmtree(paths.root)


def write_job_config(paths: JobPaths, spec: JobSpec, origin: dict[str, Any]) -> None:
    atomic_write_json(paths.config, {"fingerprint": fingerprint(spec), "job": spec_to_dict(spec), **origin,
                                     "started": _now()})


def curve_rows(outcome: JobOutcome) -> list[dict[str, Any]]:
    return [{"env_steps": p.env_steps, "wall_time": p.wall_time, **p.metrics} for p in outcome.curve]


def _curve_csv(rows: list[dict[str, Any]]) -> str:
    return _csv(rows, first=("env_steps", "wall_time"), sort_rest=True)


def _csv(rows: list[dict[str, Any]], first: tuple[str, ...], sort_rest: bool = False) -> str:
    """Rows of dicts as CSV: the ``first`` columns, then the rest (sorted, or in the rows' own order)."""
    if not rows:
        return ""
    rest = [k for k in rows[0] if k not in first]
    keys = [*first, *(sorted(rest) if sort_rest else rest)]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def write_job_outcome(paths: JobPaths, spec: JobSpec, outcome: JobOutcome,
                      machine: dict[str, str] | None = None) -> None:
    """Write the job's results, then the marker that makes the directory complete. ``machine``: where the job
    ran (:func:`hrgl_bench.machine.machine_record`), kept in final.json so a report can tell set-ups apart."""
    rows = curve_rows(outcome)
    atomic_write_json(paths.curve_json, rows)
    atomic_write_text(paths.curve_csv, _curve_csv(rows))
    atomic_write_json(paths.final, {"final": outcome.final, "wall_time": outcome.wall_time,
                                    "env_steps": outcome.env_steps, "gradient_updates": outcome.gradient_updates,
                                    "episodes": spec.final_episodes, "pretrained_low": outcome.pretrained,
                                    "diagnostics": outcome.diagnostics, "machine": machine})
    atomic_write_json(paths.trajectory, [list(map(int, rc)) for rc in outcome.trajectory])
    atomic_write_text(paths.episodes, _csv(outcome.episodes, first=()))
    names = ["config.json", "curve.json", "curve.csv", "final.json", "trajectory.json", "episodes.csv"]
    if paths.checkpoint.exists():
        names.append(CHECKPOINT)
    files = {name: file_sha256(paths.root / name) for name in names}
    atomic_write_json(paths.marker, {"fingerprint": fingerprint(spec), "files": files, "finished": _now()})


def write_job_failure(paths: JobPaths, exc: BaseException, trace: str) -> None:
    atomic_write_json(paths.error, {"error": f"{type(exc).__name__}: {exc}", "traceback": trace,
                                    "failed": _now()})


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


# --- the run manifest -----------------------------------------------------------------------------------------


def check_run_dir(out: Path, *, resume: bool, profile: str, origin: dict[str, Any]) -> dict[str, Any]:
    """The manifest this run continues, or a new one; reads only.

    A fresh run needs an empty or missing directory; ``--resume`` needs a directory of this format,
    package version and profile (or none yet). Raises :class:`IncompatibleRunError` or :class:`OutputError`.
    """
    out = Path(out)
    manifest_path = out / MANIFEST
    if out.exists() and not out.is_dir():
        raise OutputError(f"output path {out} exists and is not a directory")
    if manifest_path.exists():
        if not resume:
            raise IncompatibleRunError(f"{out} already holds a run; pass --resume to finish it, or choose "
                                       "another --run")
        manifest = read_manifest(manifest_path)
        _check_manifest(out, manifest, profile, origin)
        return manifest
    if out.is_dir() and any(p.name not in (".gitkeep", LOCK) for p in out.iterdir()):
        raise IncompatibleRunError(f"{out} is not empty and holds no {MANIFEST}: not an hrgl-bench run "
                                   "directory; choose another --run")
    return {"format": RUN_FORMAT, "format_version": RUN_FORMAT_VERSION, "profile": profile, "created": _now(),
            "suites": []}


def write_manifest(out: Path, manifest: dict[str, Any], suites: list[str], origin: dict[str, Any]) -> dict:
    """Record this run (the union of all suites run into ``out``); raises :class:`OutputError`."""
    out = Path(out)
    check_writable(out)
    manifest = {**manifest, "hrgl_bench_version": origin["hrgl_bench_version"],
                "git_commit": origin.get("git_commit"), "updated": _now(),
                "suites": sorted(set(manifest.get("suites", [])) | set(suites))}
    write_or_raise(lambda: atomic_write_json(out / MANIFEST, manifest), out)
    return manifest


def _check_manifest(out: Path, manifest: dict, profile: str, origin: dict[str, Any]) -> None:
    if manifest.get("format_version") != RUN_FORMAT_VERSION:
        raise IncompatibleRunError(f"{out} was written in run format {manifest.get('format_version')}, this "
                                   f"hrgl-bench writes format {RUN_FORMAT_VERSION}; choose another --run")
    if manifest.get("hrgl_bench_version") != origin["hrgl_bench_version"]:
        raise IncompatibleRunError(
            f"{out} was made by hrgl-bench {manifest.get('hrgl_bench_version')}, this is "
            f"{origin['hrgl_bench_version']}; results of two versions are not mixed: choose another --run")
    if manifest.get("profile") != profile:
        raise IncompatibleRunError(f"{out} was run with --profile {manifest.get('profile')}, not {profile}; "
                                   "resume it with the same profile or choose another --run")


class RunLockedError(IncompatibleRunError):
    """Another process is running into the same output directory."""


class RunLock:
    """An exclusive lock on an output directory, held for the whole of a run.

    ``flock`` on ``OUT/.lock``: a second run on the same directory is refused at once, naming the process that
    holds it; a run that dies (even by SIGKILL) releases it with its last file descriptor, so there are no stale
    locks to clean up. Worker processes inherit the descriptor, so the lock lasts while any of them writes."""

    def __init__(self, out: Path) -> None:
        self.path = Path(out) / LOCK
        self._fd: int | None = None

    def acquire(self) -> RunLock:
        if fcntl is None:
            raise OutputError(f"cannot lock {self.path.parent}: the run lock needs POSIX flock (Linux or macOS)")
        if self.path.parent.exists() and not self.path.parent.is_dir():
            raise OutputError(f"output path {self.path.parent} exists and is not a directory")
        check_writable(self.path.parent)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip() or "another process"
            os.close(fd)
            raise RunLockedError(f"{self.path.parent} is in use by {holder}; wait for it to finish, or choose "
                                 "another --run") from None
        except OSError:
            os.close(fd)
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"process {os.getpid()} on {platform.node()} (started {_now()})\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, 0)
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def write_suite_metadata(out: Path, name: str, meta: dict[str, Any]) -> None:
    """Record the suite beside its jobs; the method list keeps methods of earlier runs into this directory."""
    path = Path(out) / name / SUITE_FILE
    if path.exists():
        try:
            old = read_json(path)
            known = {m["name"] for m in meta["methods"]}
            meta = {**meta, "methods": meta["methods"] + [m for m in old.get("methods", []) if m["name"] not in known]}
        except (OSError, ValueError, KeyError, TypeError):
            pass
    write_or_raise(lambda: atomic_write_json(path, meta), out)
