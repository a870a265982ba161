"""Line numbers of keys in a TOML file, for error messages that point at the offending line.

``tomllib`` returns plain dicts without positions, so this module scans the file text once: it tracks
the current ``[table]`` / ``[[array]]`` header and records the line of every ``key = value`` under its
full dotted path (dotted and quoted keys are split the TOML way). Multi-line strings are skipped so
their contents never look like keys. Inline tables and multi-line arrays are recorded at the line of
the key that opens them (the lines inside a multi-line array are skipped, so a nested ``[1, 2]`` is never
taken for a header), which is where any key inside them is written, because a lookup falls back
to the longest recorded prefix of the dotted path (``methods.x.params.lambda_adj`` finds the line of
``params = { lambda_adj = ... }``). List indices in a key (``seeds[2]``) are ignored for the lookup.
"""

from __future__ import annotations

import re

_INDEX = re.compile(r"\[\d+\]")


def split_dotted(text: str) -> list[str]:
    """``a."b.c".d`` -> ``["a", "b.c", "d"]``; whitespace around parts is dropped."""
    parts: list[str] = []
    current: list[str] = []
    quote: str | None = None
    for ch in text:
        if quote:
            if ch == quote:
                quote = None
            else:
                current.append(ch)
        elif ch in "\"'":
            quote = ch
        elif ch == ".":
            parts.append("".join(current).strip())
            current = []
        else:
            current.append(ch)
    parts.append("".join(current).strip())
    return parts


def key_parts(dotted: str) -> list[str]:
    """The parts of a dotted key as an error names it, list indices dropped: ``env.battery_range[1]`` ->
    ``["env", "battery_range"]``."""
    return split_dotted(_INDEX.sub("", dotted))


def _key_part(line: str) -> str | None:
    """The key of a ``key = value`` line (before the first ``=`` outside quotes), if it is one."""
    quote: str | None = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "=":
            return line[:i].strip() or None
        elif ch == "#":
            return None
    return None


def _bracket_balance(text: str) -> int:
    """Open minus closed ``[`` and ``{`` outside strings and comments: > 0 while a value goes on."""
    depth = 0
    quote: str | None = None
    for ch in text:
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            break
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
    return depth


def _opens_multiline_string(value: str) -> str | None:
    """The delimiter if ``value`` opens a multi-line string that it does not close."""
    for delim in ('"""', "'''"):
        if value.startswith(delim) and value.count(delim) == 1:
            return delim
    return None


class KeyLines:
    """Dotted key path -> 1-based line number, built from a TOML document's text."""

    def __init__(self, text: str):
        self.lines: dict[str, int] = {}
        table: list[str] = []
        in_string: str | None = None
        open_value = 0  # brackets still open in a multi-line array: its lines are neither keys nor headers
        for number, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if in_string:
                if in_string in line:
                    in_string = None
                continue
            if open_value > 0:
                open_value += _bracket_balance(line)
                continue
            if not line or line.startswith("#"):
                continue
            header = re.match(r"^\[\[?(.+?)\]\]?\s*(#.*)?$", line)
            if header and not line.startswith("[]"):
                table = split_dotted(header.group(1))
                # An implicit parent table ([profiles] of [profiles.smoke]) is "defined" at its first child.
                for depth in range(1, len(table) + 1):
                    self.lines.setdefault(".".join(table[:depth]), number)
                continue
            key = _key_part(line)
            if key is None:
                continue
            path = ".".join([*table, *split_dotted(key)])
            self.lines.setdefault(path, number)
            value = line.split("=", 1)[1].strip()
            in_string = _opens_multiline_string(value)
            if in_string is None:
                open_value = max(0, _bracket_balance(value))

    def line_of(self, dotted: str) -> int | None:
        """The line of ``dotted``, or of its longest recorded prefix; None when nothing matches."""
        parts = key_parts(dotted)
        while parts:
            found = self.lines.get(".".join(parts))
            if found is not None:
                return found
            parts.pop()
        return None
