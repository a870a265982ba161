"""Every file hrgl-bench writes, and the one checkpoint format it reads back.

**Atomic writes.** :func:`atomic_write` is the single writer: the bytes go to a temporary file in the target's
directory, are flushed and fsynced, and the file is renamed over the target (then the directory is fsynced), so
a kill, a full disk or a crash never leaves a half-written file under a final name. Text, JSON, PNGs, plots and
checkpoints all go through it.

**A job's results are trusted through its marker.** A finished job directory (:class:`JobPaths`) holds a
``COMPLETE`` marker with a SHA-256 of every file the job wrote; :func:`changed_files` says which no longer
matches, and :func:`verify_checkpoint` refuses a checkpoint its marker does not vouch for.

**Checkpoints** are written and read by :mod:`hrgl_bench.checkpoint` (the one agent format, over torch);
this module holds the :class:`CheckpointError` they raise, so that code which only reports one needs no torch.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Protocol

# --- atomic writes --------------------------------------------------------------------------------------------


def _umask_mode() -> int:
    # mkstemp creates files 0600; results are ordinary files, so give them the mode open() would.
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path: str | os.PathLike[str], write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(handle)`` on a temporary file beside ``path``, then rename it to ``path``; returns ``path``."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    # Persist the rename itself; without this a power cut can forget the new directory entry.
    with contextlib.suppress(OSError):
        dir_fd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    return target


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    return atomic_write(path, lambda handle: handle.write(data))


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike[str], data: Any) -> Path:
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, allow_nan=True) + "\n")


def read_json(path: str | os.PathLike[str]) -> Any:
    return json.loads(Path(path).read_text(encoding="utf-8"))


def canonical_json(data: Any) -> str:
    """One JSON text per value (sorted keys, no spaces): what a job's fingerprint hashes and records compare by."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)


def _flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(data, dict):
        out: dict[str, Any] = {}
        for key in data:
            out.update(_flatten(data[key], f"{prefix}.{key}" if prefix else str(key)))
        return out
    return {prefix: json.loads(canonical_json(data))}


def first_difference(old: dict[str, Any], new: dict[str, Any]) -> str:
    """The first key whose value differs, as 'key: X in the directory, Y now'."""
    a, b = _flatten(old), _flatten(new)
    for key in sorted(set(a) | set(b)):
        if a.get(key, "<absent>") != b.get(key, "<absent>"):
            return f"{key}: {a.get(key, '<absent>')!r} in the directory, {b.get(key, '<absent>')!r} now"
    return "no visible difference"


# --- the checkpoint format's error ---------------------------------------------------------------------------


class CheckpointError(ValueError):
    """A file that is not a readable checkpoint of this hrgl-bench (missing, corrupt, foreign or older)."""


# --- a job directory and the completion marker that vouches for it -------------------------------------------

MARKER = "COMPLETE"
"""Written last into a job directory: the job's fingerprint and a SHA-256 of every file it wrote."""
CHECKPOINT = "checkpoint.pt"


class JobKey(Protocol):
    """What names a job's directory (a :class:`~hrgl_bench.experiment.job.JobSpec` has it)."""

    suite: str
    method: str
    seed: int


@dataclass(frozen=True)
class JobPaths:
    """The files of one job directory, ``<out>/<suite>/<method>/seed<S>/``."""

    root: Path

    @classmethod
    def of(cls, out: Path, spec: JobKey) -> JobPaths:
        return cls(Path(out) / spec.suite / spec.method / f"seed{spec.seed}")

    @property
    def config(self) -> Path:
        return self.root / "config.json"

    @property
    def curve_json(self) -> Path:
        return self.root / "curve.json"

    @property
    def curve_csv(self) -> Path:
        return self.root / "curve.csv"

    @property
    def final(self) -> Path:
        return self.root / "final.json"

    @property
    def episodes(self) -> Path:
        return self.root / "episodes.csv"

    @property
    def trajectory(self) -> Path:
        return self.root / "trajectory.json"

    @property
    def checkpoint(self) -> Path:
        return self.root / CHECKPOINT

    @property
    def error(self) -> Path:
        return self.root / "error.json"

    @property
    def marker(self) -> Path:
        return self.root / MARKER


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def changed_files(paths: JobPaths) -> str | None:
    """Why the job's files are not what its ``COMPLETE`` marker recorded (a file missing, or its SHA-256 changed),
    or None when every recorded file is intact. Resume, report, transfer, eval and render all trust a job's
    results only through this check."""
    try:
        marker = read_json(paths.marker)
        files = marker["files"]
        if not isinstance(files, dict) or not isinstance(marker.get("fingerprint"), str):
            raise TypeError
        config = read_json(paths.config)
        if not isinstance(config, dict) or config.get("fingerprint") != marker["fingerprint"]:
            return "completion marker belongs to another configuration"
    except (OSError, ValueError, KeyError, TypeError):
        return "completion marker or config.json is unreadable"
    for name, digest in files.items():
        path = paths.root / name
        if not path.is_file():
            return f"{name} is missing"
        if file_sha256(path) != digest:
            return f"{name} does not match its recorded hash (changed since the job finished)"
    return None


def verify_checkpoint(path: Path) -> None:
    """Refuse a checkpoint inside a job directory whose marker recorded another hash for it; a checkpoint
    outside any finished job is left to the checkpoint reader."""
    paths = JobPaths(Path(path).parent)
    if Path(path).name != CHECKPOINT or not paths.marker.exists():
        return
    problem = changed_files(paths)
    if problem is not None:
        raise CheckpointError(f"{path}: its job directory's {MARKER} does not vouch for it ({problem}); rerun the "
                              "job (hrgl-bench run --resume) or pass a checkpoint you trust")


# --- the run directory's manifest, and the errors of writing into it ------------------------------------------

RUN_FORMAT = "hrgl-bench-run"
RUN_FORMAT_VERSION = 1
MANIFEST = "run.json"
SUITE_FILE = "suite.json"
# OSErrors that mean "this output location cannot take our files", as opposed to a bug in a job.
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOTDIR,
                          errno.EFBIG, errno.EISDIR})


class IncompatibleRunError(RuntimeError):
    """The output directory holds results of another version, profile or job configuration."""


class OutputError(RuntimeError):
    """The output directory cannot be written (full disk, read-only, not a directory...)."""


def is_write_error(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno in WRITE_ERRNOS


def write_or_raise(write, out: Path) -> None:
    """Run ``write``; turn a full disk or a read-only location into :class:`OutputError`."""
    try:
        write()
    except OSError as exc:
        if is_write_error(exc):
            raise OutputError(f"cannot write to {out}: {exc.strerror or exc}") from None
        raise


def read_manifest(path: Path) -> dict:
    """A run directory's manifest; raises :class:`IncompatibleRunError` for an unreadable or foreign file."""
    try:
        manifest = read_json(path)
    except (OSError, ValueError) as exc:
        raise IncompatibleRunError(f"{path} is unreadable ({exc}); choose another --run") from None
    if not isinstance(manifest, dict) or manifest.get("format") != RUN_FORMAT:
        raise IncompatibleRunError(f"{path} is not an hrgl-bench run manifest; choose another --run")
    return manifest
