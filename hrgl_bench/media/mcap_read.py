"""Reading a rollout MCAP file back, tolerating faults: a complete file through its index, a truncated or
damaged one linearly up to where the data stopped (see :func:`read_mcap`)."""


from __future__ import annotations

import io
import json
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from mcap.reader import NonSeekingReader, make_reader

from hrgl_bench.media.mcap_messages import ROLLOUT_METADATA, Json


class McapReadError(ValueError):
    """A file that cannot be read as MCAP at all (not MCAP, or cut inside its header): bad input, so a ValueError
    like a bad map or suite (the command line's exit status 2)."""


@dataclass(frozen=True)
class LoggedMessage:
    topic: str
    schema: str
    log_time: int
    data: Json | None
    """The decoded JSON message, or None when read with ``decode=False``."""


@dataclass
class McapContents:
    """What :func:`read_mcap` found.

    ``complete`` is whether the file has its summary section (it was closed); ``status`` is ``complete`` or
    ``aborted`` (from the ``rollout`` metadata record), ``truncated`` (no summary: the writer died; ``error``
    says how the data ended), ``corrupt`` (closed by its writer, but damaged since) or ``unknown`` (closed, but
    not written by :class:`RolloutLogger`).
    """

    path: Path
    messages: list[LoggedMessage]
    complete: bool
    status: str
    error: str | None = None
    schemas: dict[str, bytes] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    def topic_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for m in self.messages:
            counts[m.topic] = counts.get(m.topic, 0) + 1
        return counts

    def on(self, topic: str) -> list[LoggedMessage]:
        return [m for m in self.messages if m.topic == topic]


Decode = bool | frozenset[str]


def _describe(exc: BaseException) -> str:
    kind = f"{type(exc).__module__}.{type(exc).__qualname__}".removeprefix("builtins.")
    return f"{kind}: {exc}" if str(exc) else kind


def _decode(data: bytes, topic: str, decode: Decode) -> Json | None:
    wanted = decode if isinstance(decode, bool) else topic in decode
    return json.loads(data) if wanted else None


def read_mcap(path: str | Path, *, decode: bool | Collection[str] = True) -> McapContents:
    """Read every message of an MCAP file, tolerating a missing summary.

    ``decode`` says whose JSON to parse: all messages (True), none (False: ``data`` is None) or those of the
    topics given.

    A closed file is read through its index. A file whose writer died has no summary; it is then read linearly
    and every message of every complete chunk is returned, with ``status="truncated"`` and ``error`` saying where
    the data stopped. Raises :class:`McapReadError` when the file is not MCAP or ends inside its header.
    """
    path = Path(path)
    wanted: Decode = decode if isinstance(decode, bool) else frozenset(decode)
    with open(path, "rb") as f:
        size = f.seek(0, io.SEEK_END)
        if size < 2 * len(_MCAP_MAGIC):
            raise McapReadError(f"{path}: not a readable MCAP file ({size} bytes: shorter than its start and end "
                                "marks)")
        f.seek(size - len(_MCAP_MAGIC))
        # A writer that finished wrote the closing magic; a file that has it but does not read is damaged,
        # not cut off.
        closed = f.read(len(_MCAP_MAGIC)) == _MCAP_MAGIC
        f.seek(0)
        try:
            reader = make_reader(f)
        except _READ_ERRORS as exc:
            raise McapReadError(f"{path}: not a readable MCAP file ({_describe(exc)})") from exc
        try:
            summary = reader.get_summary()
        except _READ_ERRORS:
            summary = None
        if summary is not None:
            try:
                return _read_indexed(path, reader, summary, wanted)
            except _READ_ERRORS:
                pass  # a damaged chunk or index: read what can be read, linearly
        f.seek(0)
        return _read_linear(path, f, wanted, closed)


_MCAP_MAGIC = b"\x89MCAP0\r\n"
# A damaged (bit-flipped) file can fail anywhere in the mcap package's decoders, zstd's included.
_READ_ERRORS: tuple[type[BaseException], ...] = (Exception,)


def _read_indexed(path: Path, reader, summary, decode: Decode) -> McapContents:
    messages = [LoggedMessage(channel.topic, schema.name if schema else "", message.log_time,
                              _decode(message.data, channel.topic, decode))
                for schema, channel, message in reader.iter_messages(log_time_order=False)]
    metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    status = metadata.get(ROLLOUT_METADATA, {}).get("status", "unknown")
    schemas = {s.name: s.data for s in summary.schemas.values()}
    return McapContents(path, messages, True, status, metadata.get(ROLLOUT_METADATA, {}).get("error"),
                        schemas, metadata)


def _read_linear(path: Path, f: IO[bytes], decode: Decode, closed: bool = False) -> McapContents:
    messages: list[LoggedMessage] = []
    schemas: dict[str, bytes] = {}
    failure: BaseException | None = None
    try:
        for schema, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
            if schema is not None:
                schemas.setdefault(schema.name, schema.data)
            messages.append(LoggedMessage(channel.topic, schema.name if schema else "", message.log_time,
                                          _decode(message.data, channel.topic, decode)))
    except _READ_ERRORS as exc:
        failure = exc
    if closed:
        where = f" after {len(messages)} messages ({_describe(failure)})" if failure else ""
        return McapContents(path, messages, False, "corrupt",
                            f"the file was closed by its writer but is damaged{where}; the messages before the "
                            "damage were recovered", schemas, {})
    error = "the file ends after its last complete record, without a summary section (the writer did not finish)"
    if failure is not None:
        error = (f"the data stops inside a record after {len(messages)} messages ({_describe(failure)}); messages "
                 "of complete chunks were recovered, the rest was lost when the writer died")
    return McapContents(path, messages, False, "truncated", error, schemas, {})
