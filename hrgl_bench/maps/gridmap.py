"""The map model shared by the grid and MuJoCo variants, its text format, validation and loading.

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
(metres of ``b`` cells, default 2: below the quadrotor's 4 m flight altitude).

Rows are indexed top to bottom and columns left to right; "north" is row - 1. A position is stored
as the flat index ``row * width + col``.

uavSim's PNG maps are imported by :mod:`hrgl_bench.maps.uavsim_png`. A map is named anywhere by a string
(:func:`load_map`): a shipped name, a ``.txt`` or ``.png`` path, or a ``generated:HxW:seed=S`` spec.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from scipy import ndimage

SHIPPED_MAPS = ("urban", "industrial", "mahan", "metropolis")

DEFAULT_CELL_SIZE = 10.0
DEFAULT_BUILDING_HEIGHT = 20.0
DEFAULT_HEIGHT_STEP = 5.0
# Below the quadrotor's 4 m nominal altitude (QuadrotorConfig.altitude), so it can be flown over.
DEFAULT_LOW_BUILDING_HEIGHT = 2.0
HEADER_KEYS = ("name", "cell_size", "building_height", "height_step", "low_building_height")
LOW_BUILDING_CHAR = "b"
# Largest length a header may give, m: nine height steps of it still fit a float32 height.
MAX_METRES = 10_000.0
# How many offending cells an error or a report lists before it says "and N more".
CELLS_LISTED = 5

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
        if "blocked" not in self._cache:
            self._cache["blocked"] = (self.obstacle & ~self.low) | self.nfz
        return self._cache["blocked"]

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

    def components(self) -> tuple[np.ndarray, int]:
        """4-connected components of the flyable (not blocked) cells: ``(labels, count)``, 0 = blocked."""
        if "components" not in self._cache:
            self._cache["components"] = ndimage.label(~self.blocked)
        return self._cache["components"]

    def reachable(self) -> np.ndarray:
        """Cells reachable by 4-connected moves from any landing zone, avoiding blocked cells."""
        if "reachable" not in self._cache:
            labels, _ = self.components()
            parts = np.unique(labels[self.landing & (labels > 0)])
            self._cache["reachable"] = np.isin(labels, parts) & (labels > 0)
        return self._cache["reachable"]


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


def flood_fill(passable: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """4-connected flood fill over ``passable`` from the passable ``seeds``."""
    labels, _ = ndimage.label(passable)
    parts = np.unique(labels[seeds & passable])
    return np.isin(labels, parts[parts > 0])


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
        meta[key] = value if key == "name" else _parse_float(source, i, key, value)
    return meta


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


def parse_map_text(text: str, source: str = "<string>", *, validate: bool = True,
                   sensor_half_size: int = 2, checks: MapChecks | None = None) -> GridMap:
    """Parse the text format. Raises :class:`MapError` naming the line and column of any fault."""
    lines = text.splitlines()
    stripped = [ln.strip() for ln in lines]
    if "---" in stripped:
        sep = stripped.index("---")
        meta, body, first_line = _parse_header(source, lines[:sep]), lines[sep + 1:], sep + 2
    else:
        meta, body, first_line = {}, lines, 1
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
    if validate:
        validate_map(gmap, sensor_half_size=sensor_half_size, line_offset=first_line, checks=checks)
    return gmap


# --------------------------------------------------------------------------- validation


@dataclass(frozen=True)
class MapChecks:
    """What a task needs of its map, beyond the map's own consistency."""

    sensor_half_size: int = 2
    line_of_sight: str = "segment"
    require_targets: bool = True
    """False when targets are regenerated every episode: the map's own may be absent."""
    start_cell: tuple[int, int] | None = None
    task: object | None = None
    """The :class:`~hrgl_bench.envs.config.TaskConfig`, whose sizes and memory are checked against the map
    (with ``num_envs`` envs) before anything the size of the map times the footprint is built."""
    num_envs: int = 1

    @classmethod
    def for_task(cls, config, num_envs: int = 1) -> MapChecks:
        """The checks a :class:`~hrgl_bench.envs.config.TaskConfig` implies, for a core of ``num_envs``."""
        return cls(config.sensor_half_size, config.line_of_sight, not config.random_targets, config.start_cell,
                   config, num_envs)


def format_cells(cells: np.ndarray | list | tuple, limit: int = CELLS_LISTED) -> str:
    """``"(r, c), (r, c) and 3 more"`` for (row, col) pairs."""
    cells = [tuple(int(v) for v in cell) for cell in cells]
    text = ", ".join(f"({r}, {c})" for r, c in cells[:limit])
    return text + (f" and {len(cells) - limit} more" if len(cells) > limit else "")


def _legend_hint(gmap: GridMap, kind: str) -> str:
    """How a cell kind is written in the map's own format, for error messages."""
    if gmap.origin == "uavsim":
        return {"landing": "blue pixels", "target": "non-black pixels of the target PNG"}[kind]
    if gmap.origin == "text":
        return {"landing": "'L' or 'l'", "target": "'T', 'n' or 'l'"}[kind]
    return {"landing": "landing cells", "target": "target cells"}[kind]


def validate_map(gmap: GridMap, *, sensor_half_size: int = 2, line_offset: int | None = None,
                 checks: MapChecks | None = None) -> None:
    """Raise :class:`MapError` for a map the task cannot use. Nothing is silently fixed."""
    checks = checks or MapChecks(sensor_half_size=sensor_half_size)
    src = gmap.source

    def where(r: int) -> int | None:
        return None if line_offset is None else line_offset + r

    def reject_cells(bad: np.ndarray, message: str) -> None:
        """Raise for the first (row-major) cell of ``bad``, if any."""
        if bad.any():
            r, c = map(int, np.argwhere(bad)[0])
            raise MapError(src, message, line=where(r), row=r, col=c)

    if gmap.obstacle.ndim != 2 or min(gmap.shape) == 0:
        raise MapError(src, f"the map must be a non-empty 2-D grid, got shape {gmap.obstacle.shape}")
    if checks.task is not None:
        from hrgl_bench.envs.sizing import check_core_fits

        check_core_fits(gmap.shape, checks.task, checks.num_envs, src)
    reject_cells(gmap.low & ~gmap.obstacle, "a low building must also be an obstacle")
    reject_cells(gmap.low & gmap.nfz, "a low building cannot be a no-fly zone (a building in an NFZ is an "
                 "ordinary obstacle)")
    if not gmap.landing.any():
        raise MapError(src, f"the map has no landing zone ({_legend_hint(gmap, 'landing')})")
    reject_cells(gmap.landing & (gmap.obstacle | gmap.nfz), "a landing zone lies on an obstacle or no-fly zone")
    if checks.require_targets and not gmap.target.any():
        raise MapError(src, f"the map has no target cells ({_legend_hint(gmap, 'target')}); use random "
                       "targets (random_targets=True) for a map without its own")
    reject_cells(gmap.target & gmap.obstacle, "a target lies on an obstacle")
    _check_reachability(gmap, checks, reject_cells)
    if checks.require_targets and gmap.origin != "uavsim":
        unseen = gmap.target & ~_seeable(gmap, checks)
        reject_cells(unseen, f"{int(unseen.sum())} target cell(s) cannot be seen from any cell reachable from a "
                     f"landing zone with sensor half-size {checks.sensor_half_size} (cells "
                     f"{format_cells(np.argwhere(unseen))}); the first")


def _seeable(gmap: GridMap, checks: MapChecks) -> np.ndarray:
    from hrgl_bench.maps.visibility import seeable_cells

    return seeable_cells(gmap, checks.sensor_half_size, checks.line_of_sight)


def _check_reachability(gmap: GridMap, checks: MapChecks, reject_cells) -> None:
    """Every landing cell (and the start) lies in one flyable part, and that part holds more than pads."""
    labels, _ = gmap.components()
    parts = np.unique(labels[gmap.landing])
    if len(parts) > 1:
        described = "; ".join(
            f"part {i + 1}: {int((gmap.landing & (labels == p)).sum())} landing cell(s) from "
            f"{format_cells(np.argwhere(gmap.landing & (labels == p))[:1])}" for i, p in enumerate(parts[:4]))
        raise MapError(gmap.source, f"the landing zones lie in {len(parts)} parts that no flight connects "
                       f"({described}); a UAV starting in one could never reach the others")
    part = labels == parts[0]
    if not (part & ~gmap.landing).any():
        reject_cells(gmap.landing, "the landing zone is sealed in: no cell outside landing zones can be reached "
                     "from it")
    if checks.start_cell is not None:
        r, c = checks.start_cell
        h, w = gmap.shape
        if not (0 <= r < h and 0 <= c < w):
            raise MapError(gmap.source, f"start cell ({r}, {c}) lies outside the {h}x{w} map")
        if gmap.blocked[r, c]:
            raise MapError(gmap.source, "the start cell is an obstacle or no-fly zone", row=r, col=c)
        if labels[r, c] != parts[0]:
            raise MapError(gmap.source, "no landing zone can be reached from the start cell", row=r, col=c)


def describe_map(gmap: GridMap, sensor_half_size: int = 2, line_of_sight: str = "segment") -> dict:
    """Counts of every cell kind, the reachable area and what the importer dropped, for people."""
    labels, count = gmap.components()
    reachable = gmap.reachable()
    landing_parts = set(np.unique(labels[gmap.landing]).tolist())
    cut_off = [p for p in range(1, count + 1) if p not in landing_parts]
    sizes = ndimage.sum_labels(np.ones(gmap.shape), labels, cut_off) if cut_off else []
    seen = _seeable(gmap, MapChecks(sensor_half_size, line_of_sight))
    return {
        "name": gmap.name, "size": f"{gmap.shape[0]}x{gmap.shape[1]}",
        "obstacle": int((gmap.obstacle & ~gmap.low).sum()), "low_building": int(gmap.low.sum()),
        "nfz": int(gmap.nfz.sum()), "landing": int(gmap.landing.sum()), "targets": int(gmap.target.sum()),
        "dropped_targets": len(gmap.report.dropped_targets), "reachable": int(reachable.sum()),
        "cut_off_parts": len(cut_off), "cut_off_cells": int(np.sum(sizes)),
        "unseeable_targets": int((gmap.target & ~seen).sum()),
    }


def format_report(gmap: GridMap, sensor_half_size: int = 2, line_of_sight: str = "segment") -> str:
    """A few lines for the command line: counts, reachability and everything the importer dropped."""
    d = describe_map(gmap, sensor_half_size, line_of_sight)
    lines = [f"map {d['name']} {d['size']} ({gmap.source})",
             f"  obstacles {d['obstacle']}  low buildings {d['low_building']}  no-fly {d['nfz']}  "
             f"landing {d['landing']}  targets {d['targets']}",
             f"  reachable cells {d['reachable']}; {d['cut_off_parts']} part(s) of {d['cut_off_cells']} flyable "
             "cell(s) cannot be reached from a landing zone"]
    if gmap.report.dropped_targets:
        lines.append(f"  dropped {len(gmap.report.dropped_targets)} target pixel(s) on obstacles (uavSim's rule): "
                     f"{format_cells(gmap.report.dropped_targets)}")
    if d["unseeable_targets"]:
        unseen = np.argwhere(gmap.target & ~_seeable(gmap, MapChecks(sensor_half_size, line_of_sight)))
        lines.append(f"  {d['unseeable_targets']} target(s) no reachable cell sees (kept, as uavSim does): "
                     f"{format_cells(unseen)}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- loading


def load_map_file(path: str | Path, *, sensor_half_size: int = 2, checks: MapChecks | None = None) -> GridMap:
    """A ``.txt`` map file."""
    path = Path(path)
    if path.suffix.lower() == ".png":
        from hrgl_bench.maps.uavsim_png import load_png_map

        return load_png_map(path, sensor_half_size=sensor_half_size, checks=checks)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapError(str(path), "file not found") from None
    except IsADirectoryError:
        raise MapError(str(path), "is a directory, not a map file") from None
    except UnicodeDecodeError as exc:
        raise MapError(str(path), f"not a UTF-8 text map ({exc.reason}); uavSim maps must end in .png") from None
    return parse_map_text(text, str(path), sensor_half_size=sensor_half_size, checks=checks)


def shipped_map_path(name: str) -> Path:
    key = name.lower()
    if key not in SHIPPED_MAPS:
        raise MapError(name, f"unknown map name '{name}' (shipped maps: {', '.join(SHIPPED_MAPS)}; "
                       "or pass a path to a .txt or .png map)")
    return Path(str(resources.files("hrgl_bench.assets").joinpath(f"maps/{key}.txt")))


def load_map(name_or_path: str | Path | GridMap, *, sensor_half_size: int = 2, target_map: str | Path | None = None,
             checks: MapChecks | None = None) -> GridMap:
    """A shipped map by name (``"urban"``), a ``.txt`` file, a uavSim ``.png`` (its targets from ``target_map``
    or ``<stem>_target.png`` beside it), a ``generated:HxW:seed=S`` spec, or a ready :class:`GridMap`."""
    checks = checks or MapChecks(sensor_half_size=sensor_half_size)
    if isinstance(name_or_path, GridMap):
        return name_or_path
    text = str(name_or_path)
    path = Path(text)
    if target_map is not None and path.suffix.lower() != ".png":
        raise MapError(str(target_map), f"a target PNG goes with a .png map, but the map is '{text}'")
    if text.lower() in SHIPPED_MAPS:
        return load_map_file(shipped_map_path(text), checks=checks)
    if text.lower().startswith("generated:"):
        from hrgl_bench.maps.generator import generate_map_from_spec

        return generate_map_from_spec(text)
    if path.suffix.lower() == ".png":
        from hrgl_bench.maps.uavsim_png import load_png_map

        return load_png_map(path, target_map, checks=checks)
    if path.suffix == "" and not path.exists():
        shipped_map_path(text)  # raises the "unknown map name" error listing shipped maps
    return load_map_file(path, checks=checks)


def load_task_map(config, num_envs: int = 1) -> GridMap:
    """The map of a :class:`~hrgl_bench.envs.config.TaskConfig`, validated for that task with ``num_envs``."""
    checks = MapChecks.for_task(config, num_envs)
    gmap = load_map(config.map, target_map=config.target_map, checks=checks)
    if str(config.map).lower().startswith("generated:"):
        validate_map(gmap, checks=checks)
    return gmap
