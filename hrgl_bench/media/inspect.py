"""Summarise a rollout MCAP file: ``hrgl-bench inspect FILE.mcap``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hrgl_bench.media.mcap_messages import STATIC_METADATA, TOPIC_SUMMARY
from hrgl_bench.media.mcap_read import read_mcap


def summarise_mcap(path: str | Path) -> dict[str, Any]:
    """Topics (schema and message count each), message total, time span and duration, the rollout's status, its
    map metadata and the metrics of each episode summary message. Works on truncated files too: the counts then
    cover the recovered messages and ``error`` says what happened."""
    contents = read_mcap(path, decode=[TOPIC_SUMMARY])
    topics: dict[str, dict[str, Any]] = {}
    for m in contents.messages:
        entry = topics.setdefault(m.topic, {"schema": m.schema, "count": 0})
        entry["count"] += 1
    times = [m.log_time for m in contents.messages]
    start, end = (min(times), max(times)) if times else (None, None)
    episodes = [m.data.get("metrics", {}) for m in contents.messages if m.topic == TOPIC_SUMMARY and m.data]
    return {
        "path": str(contents.path),
        "status": contents.status,
        "complete": contents.complete,
        "error": contents.error,
        "topics": dict(sorted(topics.items())),
        "message_count": len(contents.messages),
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) / 1e9 if times else 0.0,
        "map": contents.metadata.get(STATIC_METADATA, {}),
        "episodes": episodes,
    }


def _format_value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def format_summary(summary: dict[str, Any]) -> str:
    """A human-readable report of :func:`summarise_mcap`'s result."""
    lines = [f"{summary['path']}: {summary['status']}"
             + ("" if summary["complete"] else " (no summary section)")]
    if summary["error"]:
        lines.append(f"  note: {summary['error']}")
    meta = summary["map"]
    if meta:
        lines.append(f"  map {meta.get('map', '?')} {meta.get('rows', '?')}x{meta.get('cols', '?')}, "
                     f"cell {meta.get('cell_size', '?')} m")
    lines.append(f"  {summary['message_count']} messages over {summary['duration_s']:.3f} s")
    width = max((len(t) for t in summary["topics"]), default=5)
    lines.append(f"  {'topic':<{width}}  {'messages':>8}  schema")
    for topic, entry in summary["topics"].items():
        lines.append(f"  {topic:<{width}}  {entry['count']:>8}  {entry['schema']}")
    for i, metrics in enumerate(summary["episodes"]):
        values = ", ".join(f"{k} {_format_value(v)}" for k, v in metrics.items())
        lines.append(f"  episode {i}: {values}")
    if not summary["episodes"]:
        lines.append("  no episode summary in the file")
    return "\n".join(lines)
