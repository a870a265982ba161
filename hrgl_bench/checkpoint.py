"""The one agent format: a checkpoint file that cannot run code.

A checkpoint is a ``torch.save`` file holding only strings and tensors, read
back with ``torch.load(weights_only=True)``, which refuses every pickled object other than tensors and plain
containers. The structure of the payload (nested dicts, lists, tuples, numbers, strings, numpy arrays and
scalars, RNG states) travels as one JSON string; tensors and the raw bytes of numpy arrays are referenced from
it by index. So an agent's ``state_dict`` may hold any of these types, and gain fields, without this module
knowing about them. A SHA-256 over the description and the tensors' bytes, checked on reading, catches damage
that torch's reader lets through (it does not check its zip entries' CRCs). A file written by an older
hrgl-bench (which pickled arbitrary objects) is recognised by reading its pickle's opcodes, which executes
nothing, and is refused with a message saying so.

Every file is written through :func:`~hrgl_bench.storage.atomic_write`. torch is imported at this module's top:
the processes that never read or write an agent (``hrgl-bench report``, ``map``, ``demo``, every ``--help``) do
not import this module.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickletools
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hrgl_bench.storage import CheckpointError, atomic_write

CONTAINER = "hrgl-bench-checkpoint"
CONTAINER_VERSION = 2
# Markers of the formats before CONTAINER_VERSION 2: jobs.py's agent files (pickled numpy arrays, loaded with
# weights_only=False) and the Double-DQN files of the former agents/checkpoint.py.
_LEGACY_FORMATS = ("hrgl-bench-agent", "hrgl_bench.double_dqn")
_TAG = "$t"
# numpy dtype kinds a checkpoint may hold: bool, signed, unsigned, float, complex. Never object.
_ARRAY_KINDS = frozenset("biufc")


class _Encoder:
    """Splits a payload into a JSON-able skeleton and a list of tensors."""

    def __init__(self) -> None:
        self.tensors: list[torch.Tensor] = []

    def _ref(self, tensor: torch.Tensor) -> int:
        self.tensors.append(tensor)
        return len(self.tensors) - 1

    def encode(self, value: Any, where: str) -> Any:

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

        if value.dtype.kind not in _ARRAY_KINDS:
            raise TypeError(f"checkpoint payload {where}: numpy dtype {value.dtype} cannot be stored")
        raw = np.ascontiguousarray(value).reshape(-1).view(np.uint8).copy()
        return {_TAG: "ndarray", "i": self._ref(torch.from_numpy(raw)), "dtype": value.dtype.str,
                "shape": list(value.shape)}

    def _scalar(self, value: np.generic, where: str) -> dict[str, Any]:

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

        index = value.get("i")
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(self.tensors):
            raise self._corrupt(f"tensor reference {index!r} out of range")
        tensor = self.tensors[index]
        if not isinstance(tensor, torch.Tensor):
            raise self._corrupt(f"entry {index} is not a tensor")
        return tensor

    def _array(self, value: dict) -> np.ndarray | np.generic:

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

    digest = hashlib.sha256(meta.encode("utf-8"))
    for tensor in tensors:
        flat = tensor.detach().cpu().contiguous().reshape(-1)
        digest.update(f"{flat.dtype}{tuple(tensor.shape)}".encode())
        digest.update(flat.view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def write_checkpoint(path: str | os.PathLike[str], kind: str, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (see the module docstring for what it may hold) as a checkpoint of ``kind``."""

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
