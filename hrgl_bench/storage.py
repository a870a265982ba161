"""Every file hrgl-bench writes, and the one checkpoint format it reads back.

**Atomic writes.** :func:`atomic_write` is the single writer: the bytes go to a temporary file in the target's
directory, are flushed and fsynced, and the file is renamed over the target (then the directory is fsynced), so
a kill, a full disk or a crash never leaves a half-written file under a final name. Text, JSON, PNGs, plots and
checkpoints all go through it.

**A job's results are trusted through its marker.** A finished job directory (:class:`JobPaths`) holds a
``COMPLETE`` marker with a SHA-256 of every file the job wrote; :func:`changed_files` says which no longer
matches, and :func:`verify_checkpoint` refuses a checkpoint its marker does not vouch for.

**Checkpoints cannot run code.** A checkpoint is a ``torch.save`` file holding only strings and tensors, read
back with ``torch.load(weights_only=True)``, which refuses every pickled object other than tensors and plain
containers. The structure of the payload (nested dicts, lists, tuples, numbers, strings, numpy arrays and
scalars, RNG states) travels as one JSON string; tensors and the raw bytes of numpy arrays are referenced from
it by index. So an agent's ``state_dict`` may hold any of these types, and gain fields, without this module
knowing about them. A SHA-256 over the description and the tensors' bytes, checked on reading, catches damage
that torch's reader lets through (it does not check its zip entries' CRCs). A file written by an older
hrgl-bench (which pickled arbitrary objects) is recognised by reading its pickle's opcodes, which executes
nothing, and is refused with a message saying so.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import io
import json
import os
import pickletools
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, Protocol

import numpy as np

# torch is imported by the functions that read and write checkpoints, not here: the atomic writers are also what
# `hrgl-bench map` and `demo` write with, and torch's import would be most of their run (2-3 s on 2 cores).
if TYPE_CHECKING:
    import torch


def _torch():
    """torch, imported at the first checkpoint read or write: the rest of this module (atomic writes, JSON, the
    job layout) serves processes that never load torch, such as ``hrgl-bench report`` and every ``--help``."""
    import torch

    return torch


CONTAINER = "hrgl-bench-checkpoint"
CONTAINER_VERSION = 2
# Markers of the formats before CONTAINER_VERSION 2: jobs.py's agent files (pickled numpy arrays, loaded with
# weights_only=False) and the Double-DQN files of the former agents/checkpoint.py.
_LEGACY_FORMATS = ("hrgl-bench-agent", "hrgl_bench.double_dqn")
_TAG = "$t"
# numpy dtype kinds a checkpoint may hold: bool, signed, unsigned, float, complex. Never object.
_ARRAY_KINDS = frozenset("biufc")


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


# --- the checkpoint format ------------------------------------------------------------------------------------


class CheckpointError(ValueError):
    """A file that is not a readable checkpoint of this hrgl-bench (missing, corrupt, foreign or older)."""


class _Encoder:
    """Splits a payload into a JSON-able skeleton and a list of tensors."""

    def __init__(self) -> None:
        self.tensors: list[torch.Tensor] = []

    def _ref(self, tensor: torch.Tensor) -> int:
        self.tensors.append(tensor)
        return len(self.tensors) - 1

    def encode(self, value: Any, where: str) -> Any:
        torch = _torch()

        if value is None or isinstance(value, bool | int | float | str):
            return value
        if isinstance(value, torch.Tensor):
            return {_TAG: "tensor", "i": self._ref(value.detach().cpu())}
        if isinstance(value, np.ndarray):
            return self._array(value, where)
        if isinstance(value, np.generic):
            return self._scalar(value, where)
        if isinstance(value, tuple):
            return {_TAG: "tuple", "items": [self.encode(v, f"{where}[{i}]") for i, v in enumerate(value)]}
        if isinstance(value, list):
            return [self.encode(v, f"{where}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, dict):
            return self._dict(value, where)
        raise TypeError(f"checkpoint payload {where}: cannot store a {type(value).__name__} (tensors, numpy arrays, "
                        "numbers, strings, None and dicts/lists/tuples of them only)")

    def _array(self, value: np.ndarray, where: str) -> dict[str, Any]:
        torch = _torch()

        if value.dtype.kind not in _ARRAY_KINDS:
            raise TypeError(f"checkpoint payload {where}: numpy dtype {value.dtype} cannot be stored")
        raw = np.ascontiguousarray(value).reshape(-1).view(np.uint8).copy()
        return {_TAG: "ndarray", "i": self._ref(torch.from_numpy(raw)), "dtype": value.dtype.str,
                "shape": list(value.shape)}

    def _scalar(self, value: np.generic, where: str) -> dict[str, Any]:
        torch = _torch()

        if value.dtype.kind not in _ARRAY_KINDS:
            raise TypeError(f"checkpoint payload {where}: numpy dtype {value.dtype} cannot be stored")
        return {_TAG: "ndarray", "i": self._ref(torch.from_numpy(np.asarray(value).reshape(-1).view(np.uint8)
                                                                  .copy())),
                "dtype": value.dtype.str, "shape": None}

    def _dict(self, value: dict, where: str) -> Any:
        if all(isinstance(k, str) for k in value) and _TAG not in value:
            return {k: self.encode(v, f"{where}.{k}") for k, v in value.items()}
        # Optimiser states have int keys; JSON objects do not, so such dicts travel as key-value pairs.
        return {_TAG: "dict", "items": [[self.encode(k, f"{where} key"), self.encode(v, f"{where}[{k!r}]")]
                                        for k, v in value.items()]}


class _Decoder:
    def __init__(self, tensors: list[Any], source: Path) -> None:
        self.tensors = tensors
        self.source = source

    def _corrupt(self, what: str) -> CheckpointError:
        return CheckpointError(f"{self.source}: corrupt checkpoint ({what})")

    def decode(self, value: Any) -> Any:
        if isinstance(value, list):
            return [self.decode(v) for v in value]
        if not isinstance(value, dict):
            return value
        tag = value.get(_TAG)
        if tag is None:
            return {k: self.decode(v) for k, v in value.items()}
        if tag == "tuple":
            return tuple(self.decode(v) for v in self._items(value))
        if tag == "dict":
            pairs = self._items(value)
            if not all(isinstance(p, list) and len(p) == 2 for p in pairs):
                raise self._corrupt("a dict entry is not a key-value pair")
            try:
                return {self.decode(k): self.decode(v) for k, v in pairs}
            except TypeError:
                raise self._corrupt("an unhashable dict key") from None
        if tag == "tensor":
            return self._tensor(value)
        if tag == "ndarray":
            return self._array(value)
        raise self._corrupt(f"unknown entry type {tag!r}")

    def _items(self, value: dict) -> list:
        items = value.get("items")
        if not isinstance(items, list):
            raise self._corrupt(f"a {value[_TAG]} without items")
        return items

    def _tensor(self, value: dict) -> torch.Tensor:
        torch = _torch()

        index = value.get("i")
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(self.tensors):
            raise self._corrupt(f"tensor reference {index!r} out of range")
        tensor = self.tensors[index]
        if not isinstance(tensor, torch.Tensor):
            raise self._corrupt(f"entry {index} is not a tensor")
        return tensor

    def _array(self, value: dict) -> np.ndarray | np.generic:
        torch = _torch()

        raw = self._tensor(value)
        try:
            dtype = np.dtype(value.get("dtype"))
        except (TypeError, ValueError):
            raise self._corrupt(f"unknown numpy dtype {value.get('dtype')!r}") from None
        shape = value.get("shape")
        if dtype.kind not in _ARRAY_KINDS or raw.dtype != torch.uint8 or raw.dim() != 1:
            raise self._corrupt(f"array of dtype {dtype} stored as {raw.dtype}")
        if shape is not None and not (isinstance(shape, list) and all(
                isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape)):
            raise self._corrupt(f"array shape {shape!r}")
        count = 1 if shape is None else int(np.prod(shape, dtype=np.int64))
        if raw.numel() != count * dtype.itemsize:
            raise self._corrupt(f"array of {count} x {dtype} holds {raw.numel()} bytes")
        flat = raw.numpy().view(dtype).copy()
        return flat[0] if shape is None else flat.reshape(shape)


def _digest(meta: str, tensors: list[torch.Tensor]) -> str:
    """SHA-256 of the description and every tensor's dtype, shape and bytes: torch does not check the CRCs of
    its zip entries, so without this a flipped bit in the weights would load as different weights."""
    torch = _torch()

    digest = hashlib.sha256(meta.encode("utf-8"))
    for tensor in tensors:
        flat = tensor.detach().cpu().contiguous().reshape(-1)
        digest.update(f"{flat.dtype}{tuple(tensor.shape)}".encode())
        digest.update(flat.view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def write_checkpoint(path: str | os.PathLike[str], kind: str, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (see the module docstring for what it may hold) as a checkpoint of ``kind``."""
    torch = _torch()

    encoder = _Encoder()
    skeleton = encoder.encode(payload, "payload")
    meta = json.dumps(skeleton, allow_nan=True)
    document = {"container": CONTAINER, "version": CONTAINER_VERSION, "kind": kind, "meta": meta,
                "tensors": encoder.tensors, "sha256": _digest(meta, encoder.tensors)}
    return atomic_write(path, lambda handle: torch.save(document, handle))


def _legacy_format(data: bytes) -> str | None:
    """The legacy format named in a torch file's pickle, found by parsing opcodes without running any."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            names = [n for n in archive.namelist() if n.endswith("data.pkl")]
            if not names:
                return None
            pickled = archive.read(names[0])
        for _, arg, _ in pickletools.genops(pickled):
            if isinstance(arg, str) and arg in _LEGACY_FORMATS:
                return arg
    except Exception:  # noqa: BLE001 -- any parse failure just means "not a legacy checkpoint we recognise"
        return None
    return None


def _older(source: Path, detail: str) -> CheckpointError:
    return CheckpointError(f"{source}: checkpoint written by an older version of hrgl-bench ({detail}); it cannot "
                           "be read safely: retrain with this version")


def _load_document(source: Path) -> dict[str, Any]:
    torch = _torch()

    if not source.exists():
        raise CheckpointError(f"{source}: checkpoint not found")
    if not source.is_file():
        raise CheckpointError(f"{source}: not a checkpoint file (it is a directory or a special file)")
    data = source.read_bytes()
    if not data:
        raise CheckpointError(f"{source}: empty file, not a checkpoint")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch warns about foreign pickle protocols before refusing them
            document = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 -- torch raises many types for foreign or damaged files
        legacy = _legacy_format(data)
        if legacy is not None:
            raise _older(source, f"format '{legacy}' pickles Python objects") from None
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if "weights_only" in reason or "Unsupported global" in str(exc):
            reason = "it holds pickled Python objects, which are never loaded"
        raise CheckpointError(f"{source}: not a readable hrgl-bench checkpoint ({reason[:200]})") from None
    if isinstance(document, dict) and document.get("format") in _LEGACY_FORMATS:
        raise _older(source, f"format '{document['format']}' version {document.get('version')}")
    if not isinstance(document, dict) or document.get("container") != CONTAINER:
        raise CheckpointError(f"{source}: not an hrgl-bench checkpoint")
    return document


def read_checkpoint(path: str | os.PathLike[str], kind: str) -> dict[str, Any]:
    """The payload of a checkpoint of ``kind``; :class:`CheckpointError` for anything else."""
    torch = _torch()

    source = Path(path)
    document = _load_document(source)
    version = document.get("version")
    if not isinstance(version, int) or isinstance(version, bool):
        raise CheckpointError(f"{source}: corrupt checkpoint (version {version!r})")
    if version < CONTAINER_VERSION:
        raise _older(source, f"container version {version}")
    if version > CONTAINER_VERSION:
        raise CheckpointError(f"{source}: checkpoint written by a newer hrgl-bench (container version {version}, "
                              f"this version reads {CONTAINER_VERSION}); upgrade hrgl-bench")
    if document.get("kind") != kind:
        raise CheckpointError(f"{source}: a '{document.get('kind')}' checkpoint, not a '{kind}' checkpoint")
    meta, tensors = document.get("meta"), document.get("tensors")
    if not isinstance(meta, str) or not isinstance(tensors, list) or not all(
            isinstance(t, torch.Tensor) for t in tensors):
        raise CheckpointError(f"{source}: corrupt checkpoint (no payload)")
    if document.get("sha256") != _digest(meta, tensors):
        raise CheckpointError(f"{source}: corrupt checkpoint (its contents do not match the checksum written "
                              "with them)")
    try:
        skeleton = json.loads(meta)
    except ValueError as exc:
        raise CheckpointError(f"{source}: corrupt checkpoint (payload: {exc})") from None
    payload = _Decoder(tensors, source).decode(skeleton)
    if not isinstance(payload, dict):
        raise CheckpointError(f"{source}: corrupt checkpoint (payload is not a mapping)")
    return payload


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
