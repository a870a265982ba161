"""The map model shared by the grid and MuJoCo variants and its text format.

Cell kinds
----------
Each cell combines: *obstacle* (a building: blocks line of sight), *low building* (an obstacle lower than
the flight altitude: it blocks sight but can be flown over, uavSim's green-only cells), *no-fly zone* (blocks
flight, not sight), *landing zone* and *target*. The UAV may not enter ``blocked`` cells: obstacles that are
not low buildings, and NFZs.

Text format (``*.txt``)
-----------------------
An optional header of ``key: value`` lines ends at a line holding only ``---``. Header lines that
start with ``#`` are comments. Every line after ``---`` (or every line, when there is no header) is
one row of the grid, top row first, one character per cell:

====  ==========================================================
char  cell attributes
====  ==========================================================
``.``  free
``T``  target
``#``  obstacle (building) of the default height
``1-9`` obstacle whose height is the digit times ``height_step`` metres
``b``  low building: blocks sight, can be flown over (``low_building_height`` metres)
``N``  no-fly zone (NFZ)
``n``  NFZ that is also a target (it can be seen from outside)
``X``  obstacle that is also an NFZ
``L``  landing zone
``l``  landing zone that is also a target
====  ==========================================================

Header keys: ``name``, ``cell_size`` (metres per cell, default 10), ``building_height`` (metres of
``#`` cells, default 20), ``height_step`` (metres per height digit, default 5) and ``low_building_height``
(metres of ``b`` cells, default 2: below the quadrotor's 4 m flight altitude). Two more are task presets
rather than map layers, read by :mod:`~hrgl_bench.maps.shipped` (:func:`read_presets`) and required of a
shipped map: ``global_pool`` (the pooling g, a positive integer) and ``battery_range`` (``lo, hi``: the
range the initial battery is drawn from, integers with ``1 <= lo <= hi``).

Rows are indexed top to bottom and columns left to right; "north" is row - 1. A position is stored
as the flat index ``row * width + col`` (:meth:`GridMap.index_of`, :meth:`GridMap.cell_of`).

The layers above this module: :mod:`~hrgl_bench.maps.graph` (a map's grid graph, BFS, components and
reachable cells), :mod:`~hrgl_bench.maps.visibility`, :mod:`~hrgl_bench.maps.validation`, the PNG importer
:mod:`~hrgl_bench.maps.uavsim_png`, the :mod:`~hrgl_bench.maps.generator` and, on top,
:mod:`~hrgl_bench.maps.loader`, where a map is named by a string (:func:`~hrgl_bench.maps.loader.load_map`):
a shipped name, a ``.txt`` or ``.png`` path, or a ``generated:HxW:seed=S`` spec.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TypeVar

import numpy as np

T = TypeVar("T")

DEFAULT_CELL_SIZE = 10.0
DEFAULT_BUILDING_HEIGHT = 20.0
DEFAULT_HEIGHT_STEP = 5.0
# Below the quadrotor's 4 m nominal altitude (QuadrotorConfig.altitude), so it can be flown over.
DEFAULT_LOW_BUILDING_HEIGHT = 2.0
# The task presets a shipped map's header gives (see hrgl_bench.maps.shipped); not part of the map model.
PRESET_KEYS = ("global_pool", "battery_range")
HEADER_KEYS = ("name", "cell_size", "building_height", "height_step", "low_building_height", *PRESET_KEYS)
LOW_BUILDING_CHAR = "b"
# Largest length a header may give, m: nine height steps of it still fit a float32 height.
MAX_METRES = 10_000.0
# How many offending cells an error or a report lists before it says "and N more".
CELLS_LISTED = 5
# The line-of-sight rules of hrgl_bench.maps.visibility, named in this numpy-only module so that a task config
# can check a rule's name without loading numba.
LINE_OF_SIGHT_RULES = ("segment", "uavsim")
DEFAULT_LINE_OF_SIGHT = "segment"
"""The rule every task uses unless its config says otherwise (``TaskConfig.line_of_sight`` reads it)."""
DEFAULT_SENSOR_HALF_SIZE = 2
"""The camera footprint's half-size r, (2r+1)^2 cells, unless a task says otherwise (``TaskConfig.sensor_half_size``
reads it; the maps' checks of target visibility and landing reach default to it)."""

# char -> (obstacle, nfz, landing, target); digits and the low building are handled separately.
LEGEND: dict[str, tuple[bool, bool, bool, bool]] = {
    ".": (False, False, False, False),
    "T": (False, False, False, True),
    "#": (True, False, False, False),
    "N": (False, True, False, False),
    "n": (False, True, False, True),
    "X": (True, True, False, False),
    "L": (False, False, True, False),
    "l": (False, False, True, True),
}
VALID_CHARS = "".join(LEGEND) + LOW_BUILDING_CHAR + "123456789"


class MapError(ValueError):
    """A map that cannot be used, with the source file and, where known, its line/row/column."""

    def __init__(self, source: str, message: str, *, line: int | None = None,
                 row: int | None = None, col: int | None = None):
        self.source, self.line, self.row, self.col = source, line, row, col
        where = [source]
        if line is not None:
            where.append(f"line {line}")
        if row is not None:
            where.append(f"row {row}")
        if col is not None:
            where.append(f"column {col}")
        super().__init__(f"{', '.join(where)}: {message}")


def index_of(row: np.ndarray | int, col: np.ndarray | int, width: int) -> np.ndarray | int:
    """The flat cell index ``row * width + col`` of (arrays of) row and column on a map ``width`` wide."""
    return row * width + col


def cell_of(index: np.ndarray | int, width: int) -> tuple[np.ndarray, np.ndarray] | tuple[int, int]:
    """``(row, col)`` of (an array of) flat cell indices on a map ``width`` wide: the inverse of :func:`index_of`.
    A Python int gives Python ints, an array gives two arrays of its dtype. Code that holds the map calls
    :meth:`GridMap.cell_of`; this form serves code that holds only a width (a layout, a table, a log)."""
    return divmod(index, width)


@dataclass(frozen=True)
class MapReport:
    """What an importer changed or could not use, so that nothing is hidden (see :func:`describe_map`)."""

    dropped_targets: tuple[tuple[int, int], ...] = ()
    """(row, col) of target pixels on obstacles, which uavSim drops and so does the importer."""
    unseeable_targets: tuple[tuple[int, int], ...] = ()
    """(row, col) of kept targets that no reachable cell sees: uavSim keeps (and scores) them too."""


@dataclass(frozen=True, eq=False)
class GridMap:
    """Static layers of one map. All layers are ``(height, width)``; ``heights`` is in metres.

    ``obstacle`` holds every building (all block line of sight); ``low`` marks the buildings among them that
    can be flown over. ``origin`` is ``"uavsim"`` for imported uavSim maps, whose targets follow uavSim's rules
    (unseeable targets are kept and reported rather than rejected).
    """

    name: str
    obstacle: np.ndarray
    nfz: np.ndarray
    landing: np.ndarray
    target: np.ndarray
    heights: np.ndarray
    cell_size: float = DEFAULT_CELL_SIZE
    source: str = "<memory>"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)
    low: np.ndarray | None = None
    origin: str = "text"
    report: MapReport = field(default_factory=MapReport)

    def __post_init__(self) -> None:
        if self.low is None:
            object.__setattr__(self, "low", np.zeros(np.shape(self.obstacle), dtype=bool))

    @property
    def shape(self) -> tuple[int, int]:
        return self.obstacle.shape

    @property
    def num_cells(self) -> int:
        return self.obstacle.size

    @property
    def blocked(self) -> np.ndarray:
        """Cells the UAV may not enter: obstacles other than low buildings, and NFZs."""
        return self.memo("blocked", lambda: (self.obstacle & ~self.low) | self.nfz)

    def to_text(self) -> str:
        """Serialise in the text format; ``parse_map_text(m.to_text())`` reproduces ``m``."""
        step = DEFAULT_HEIGHT_STEP
        building = _text_building_height(self, step)
        low_height = _text_low_height(self)
        rows = ["".join(_cell_char(self, r, c, step, building) for c in range(self.shape[1]))
                for r in range(self.shape[0])]
        header = [f"name: {self.name}", f"cell_size: {self.cell_size:g}",
                  f"building_height: {building:g}", f"height_step: {step:g}"]
        if self.low.any():
            header.append(f"low_building_height: {low_height:g}")
        return "\n".join(header + ["---"] + rows) + "\n"

    def index_of(self, row: np.ndarray | int, col: np.ndarray | int) -> np.ndarray | int:
        """The flat cell index ``row * width + col`` of (arrays of) row and column (:func:`index_of`)."""
        return index_of(row, col, self.shape[1])

    def cell_of(self, index: np.ndarray | int) -> tuple[np.ndarray, np.ndarray] | tuple[int, int]:
        """``(row, col)`` of (an array of) flat cell indices (:func:`cell_of`)."""
        return cell_of(index, self.shape[1])

    def memo(self, key: object, build: Callable[[], T]) -> T:
        """``build()``, computed once per map and ``key``: what the modules above derive from a map (its graph,
        visibility tables, target-eligible cells) is kept with the map, which is immutable."""
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

    def with_targets(self, target: np.ndarray) -> GridMap:
        """This map with other targets. What :meth:`memo` holds derives from the obstacles, NFZs and landing zones
        alone, so the copy starts with it."""
        return replace(self, target=target, _cache=dict(self._cache))


def _text_building_height(m: GridMap, step: float) -> float:
    """The height to write for '#' and 'X' cells, so heights the digits cannot express survive.

    'X' cells have no digit form, so their height wins; else the first obstacle height that is not a
    digit times ``step``; else the default. The format holds one such height, so others still round.
    """
    candidates = m.heights[m.obstacle & m.nfz]
    if not candidates.size:
        h = m.heights[m.obstacle & ~m.low]
        digits = np.rint(h / step)
        candidates = h[(digits < 1) | (digits > 9) | (np.abs(digits * step - h) > 1e-6)]
    if candidates.size and np.isfinite(candidates[0]) and candidates[0] > 0:
        return float(candidates[0])
    return DEFAULT_BUILDING_HEIGHT


def _text_low_height(m: GridMap) -> float:
    heights = m.heights[m.low]
    if heights.size and np.isfinite(heights[0]) and heights[0] > 0:
        return float(heights[0])
    return DEFAULT_LOW_BUILDING_HEIGHT


def _cell_char(m: GridMap, r: int, c: int, step: float, building: float = DEFAULT_BUILDING_HEIGHT) -> str:
    if m.low[r, c] and not (m.nfz[r, c] or m.landing[r, c] or m.target[r, c]):
        return LOW_BUILDING_CHAR
    if m.obstacle[r, c] and not m.nfz[r, c] and not m.low[r, c]:
        h = float(m.heights[r, c])
        if abs(h - building) < 1e-6:
            return "#"
        digit = int(round(h / step))
        if 1 <= digit <= 9 and abs(digit * step - h) < 1e-6:
            return str(digit)
        return "#"
    flags = (bool(m.obstacle[r, c]), bool(m.nfz[r, c]), bool(m.landing[r, c]), bool(m.target[r, c]))
    if not m.low[r, c]:
        for ch, f in LEGEND.items():
            if f == flags:
                return ch
    raise MapError(m.source, f"cell has no character for attributes {flags} (low building {bool(m.low[r, c])})",
                   row=r, col=c)


def format_cells(cells: np.ndarray | list | tuple, limit: int = CELLS_LISTED) -> str:
    """``"(r, c), (r, c) and 3 more"`` for (row, col) pairs."""
    cells = [tuple(int(v) for v in cell) for cell in cells]
    text = ", ".join(f"({r}, {c})" for r, c in cells[:limit])
    return text + (f" and {len(cells) - limit} more" if len(cells) > limit else "")


# --------------------------------------------------------------------------- text format


def _parse_float(source: str, line_no: int, key: str, value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise MapError(source, f"header key '{key}' expects a number, got '{value}'", line=line_no) from None
    if not np.isfinite(number) or number <= 0:
        raise MapError(source, f"header key '{key}' must be a positive number, got '{value}'", line=line_no)
    if number > MAX_METRES:
        raise MapError(source, f"header key '{key}' must be at most {MAX_METRES:g} metres, got '{value}'",
                       line=line_no)
    return number


def _parse_preset(source: str, line_no: int, key: str, value: str) -> int | tuple[int, int]:
    """``global_pool``: a positive integer; ``battery_range``: ``lo, hi`` integers with 1 <= lo <= hi."""
    parts = [part.strip() for part in value.split(",")]
    want = 1 if key == "global_pool" else 2
    if len(parts) != want or not all(part.isascii() and part.isdigit() for part in parts):
        shape = "a positive integer" if want == 1 else "two integers 'lo, hi'"
        raise MapError(source, f"header key '{key}' expects {shape}, got '{value}'", line=line_no)
    numbers = tuple(int(part) for part in parts)
    if numbers[0] < 1 or numbers != tuple(sorted(numbers)):
        raise MapError(source, f"header key '{key}' must be >= 1 (and lo <= hi), got '{value}'", line=line_no)
    return numbers[0] if want == 1 else numbers


def _parse_value(source: str, line_no: int, key: str, value: str):
    if key == "name":
        return value
    if key in PRESET_KEYS:
        return _parse_preset(source, line_no, key, value)
    return _parse_float(source, line_no, key, value)


def _parse_header(source: str, lines: list[str]) -> dict:
    meta: dict = {}
    for i, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if ":" not in line:
            raise MapError(source, f"header line must be 'key: value', got '{line}'", line=i)
        key, value = (part.strip() for part in line.split(":", 1))
        if key not in HEADER_KEYS:
            raise MapError(source, f"unknown header key '{key}' (expected one of {', '.join(HEADER_KEYS)})",
                           line=i)
        meta[key] = _parse_value(source, i, key, value)
    return meta


def _split_text(text: str, source: str) -> tuple[dict, list[str], int]:
    """The parsed header, the grid rows and the file line of the first grid row."""
    lines = text.splitlines()
    stripped = [ln.strip() for ln in lines]
    if "---" in stripped:
        sep = stripped.index("---")
        return _parse_header(source, lines[:sep]), lines[sep + 1:], sep + 2
    return {}, lines, 1


def read_presets(text: str, source: str = "<string>") -> dict:
    """The task presets (:data:`PRESET_KEYS`) a map text's header gives, in that order."""
    meta, _, _ = _split_text(text, source)
    return {key: meta[key] for key in PRESET_KEYS if key in meta}


# Per byte of a grid row: index into _KINDS, or -1 for a character outside the legend.
_KIND_CHARS = "".join(LEGEND) + LOW_BUILDING_CHAR + "123456789"
_KIND_OF_BYTE = np.full(256, -1, dtype=np.int16)
for _k, _ch in enumerate(_KIND_CHARS):
    _KIND_OF_BYTE[ord(_ch)] = _k
# Per kind: obstacle, nfz, landing, target, low.
_KIND_FLAGS = np.array([(*LEGEND[ch], False) for ch in LEGEND] + [(True, False, False, False, True)]
                       + [(True, False, False, False, False)] * 9, dtype=bool)


def _grid_bytes(source: str, body: list[str], first_line: int) -> np.ndarray:
    """The grid rows as an ``(H, W)`` uint8 array of characters; ragged or non-ASCII rows raise."""
    width = len(body[0])
    if width == 0:
        raise MapError(source, "the first grid row is empty", line=first_line, row=0)
    for r, row in enumerate(body):
        if len(row) != width:
            raise MapError(source, f"ragged row: {len(row)} cells where the first row has {width}",
                           line=first_line + r, row=r)
        if not row.isascii():
            c = next(i for i, ch in enumerate(row) if not ch.isascii())
            raise MapError(source, f"unknown character {row[c]!r} (expected one of '{VALID_CHARS}')",
                           line=first_line + r, row=r, col=c)
    return np.frombuffer("".join(body).encode("ascii"), dtype=np.uint8).reshape(len(body), width)


def parse_grid_text(text: str, source: str = "<string>") -> tuple[GridMap, int]:
    """Parse the text format, unvalidated, and give the file line of the first grid row (for the line numbers
    of validation errors; :func:`hrgl_bench.maps.loader.parse_map_text` validates). Raises :class:`MapError`
    naming the line and column of any fault of the format itself."""
    meta, body, first_line = _split_text(text, source)
    while body and not body[-1].strip():
        body = body[:-1]
    if not body:
        raise MapError(source, "the map has no grid rows")
    chars = _grid_bytes(source, [row.rstrip("\r") for row in body], first_line)
    kinds = _KIND_OF_BYTE[chars]
    if (kinds < 0).any():
        r, c = map(int, np.argwhere(kinds < 0)[0])
        raise MapError(source, f"unknown character {chr(chars[r, c])!r} (expected one of '{VALID_CHARS}')",
                       line=first_line + r, row=r, col=c)
    flags = _KIND_FLAGS[kinds]
    step = meta.get("height_step", DEFAULT_HEIGHT_STEP)
    heights = np.zeros(chars.shape, dtype=np.float32)
    digit = (chars >= ord("1")) & (chars <= ord("9"))
    heights[digit] = (chars[digit] - ord("0")) * step
    heights[(chars == ord("#")) | (chars == ord("X"))] = meta.get("building_height", DEFAULT_BUILDING_HEIGHT)
    heights[flags[..., 4]] = meta.get("low_building_height", DEFAULT_LOW_BUILDING_HEIGHT)
    gmap = GridMap(
        name=str(meta.get("name", Path(source).stem)), obstacle=flags[..., 0].copy(), nfz=flags[..., 1].copy(),
        landing=flags[..., 2].copy(), target=flags[..., 3].copy(), heights=heights, low=flags[..., 4].copy(),
        cell_size=float(meta.get("cell_size", DEFAULT_CELL_SIZE)), source=source,
    )
    return gmap, first_line

