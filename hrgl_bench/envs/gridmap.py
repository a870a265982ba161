"""The map model shared by the grid and MuJoCo variants, its text format and its PNG import.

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
``N``  no-fly zone (NFZ)
``n``  NFZ that is also a target (it can be seen from outside)
``X``  obstacle that is also an NFZ
``L``  landing zone
``l``  landing zone that is also a target
====  ==========================================================

Header keys: ``name``, ``cell_size`` (metres per cell, default 10), ``building_height`` (metres of
``#`` cells, default 20) and ``height_step`` (metres per height digit, default 5).

Rows are indexed top to bottom and columns left to right; "north" is row - 1. A position is stored
as the flat index ``row * width + col``.

PNG import follows uavSim: one pixel per cell, red = NFZ, green = obstacle, blue = landing zone,
yellow (red + green) = obstacle and NFZ; an optional second PNG of the same size marks targets white.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

SHIPPED_MAPS = ("urban", "industrial", "mahan", "metropolis")

DEFAULT_CELL_SIZE = 10.0
DEFAULT_BUILDING_HEIGHT = 20.0
DEFAULT_HEIGHT_STEP = 5.0
HEADER_KEYS = ("name", "cell_size", "building_height", "height_step")

# char -> (obstacle, nfz, landing, target); digits are handled separately.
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
VALID_CHARS = "".join(LEGEND) + "123456789"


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


@dataclass(frozen=True, eq=False)
class GridMap:
    """Static layers of one map. All layers are ``(height, width)``; ``heights`` is in metres."""

    name: str
    obstacle: np.ndarray
    nfz: np.ndarray
    landing: np.ndarray
    target: np.ndarray
    heights: np.ndarray
    cell_size: float = DEFAULT_CELL_SIZE
    source: str = "<memory>"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.obstacle.shape

    @property
    def num_cells(self) -> int:
        return self.obstacle.size

    @property
    def blocked(self) -> np.ndarray:
        """Cells the UAV may not enter: obstacles and NFZs."""
        return self.obstacle | self.nfz

    def to_text(self) -> str:
        """Serialise in the text format; ``parse_map_text(m.to_text())`` reproduces ``m``."""
        rows = []
        step = DEFAULT_HEIGHT_STEP
        building = _text_building_height(self, step)
        for r in range(self.shape[0]):
            chars = []
            for c in range(self.shape[1]):
                chars.append(_cell_char(self, r, c, step, building))
            rows.append("".join(chars))
        header = [f"name: {self.name}", f"cell_size: {self.cell_size:g}",
                  f"building_height: {building:g}", f"height_step: {step:g}"]
        return "\n".join(header + ["---"] + rows) + "\n"

    def reachable(self) -> np.ndarray:
        """Cells reachable by 4-connected moves from any landing zone, avoiding blocked cells."""
        if "reachable" not in self._cache:
            self._cache["reachable"] = flood_fill(~self.blocked, self.landing)
        return self._cache["reachable"]


def _text_building_height(m: GridMap, step: float) -> float:
    """The height to write for '#' and 'X' cells, so heights the digits cannot express survive.

    'X' cells have no digit form, so their height wins; else the first obstacle height that is not a
    digit times ``step``; else the default. The format holds one such height, so others still round.
    """
    candidates = m.heights[m.obstacle & m.nfz]
    if not candidates.size:
        h = m.heights[m.obstacle]
        digits = np.rint(h / step)
        candidates = h[(digits < 1) | (digits > 9) | (np.abs(digits * step - h) > 1e-6)]
    if candidates.size and np.isfinite(candidates[0]) and candidates[0] > 0:
        return float(candidates[0])
    return DEFAULT_BUILDING_HEIGHT


def _cell_char(m: GridMap, r: int, c: int, step: float, building: float = DEFAULT_BUILDING_HEIGHT) -> str:
    if m.obstacle[r, c] and not m.nfz[r, c]:
        h = float(m.heights[r, c])
        if abs(h - building) < 1e-6:
            return "#"
        digit = int(round(h / step))
        if 1 <= digit <= 9 and abs(digit * step - h) < 1e-6:
            return str(digit)
        return "#"
    flags = (bool(m.obstacle[r, c]), bool(m.nfz[r, c]), bool(m.landing[r, c]), bool(m.target[r, c]))
    for ch, f in LEGEND.items():
        if f == flags:
            return ch
    raise MapError(m.source, f"cell has no character for attributes {flags}", row=r, col=c)


def flood_fill(passable: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """4-connected flood fill over ``passable`` from the passable ``seeds``."""
    h, w = passable.shape
    seen = seeds & passable
    queue = deque(zip(*np.nonzero(seen), strict=True))
    while queue:
        r, c = queue.popleft()
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            nr, nc = r + dr, c + dc
            if 0 <= nr < h and 0 <= nc < w and passable[nr, nc] and not seen[nr, nc]:
                seen[nr, nc] = True
                queue.append((nr, nc))
    return seen


def _parse_float(source: str, line_no: int, key: str, value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise MapError(source, f"header key '{key}' expects a number, got '{value}'", line=line_no) from None
    if not np.isfinite(number) or number <= 0:
        raise MapError(source, f"header key '{key}' must be a positive number, got '{value}'", line=line_no)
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


def parse_map_text(text: str, source: str = "<string>", *, validate: bool = True,
                   sensor_half_size: int = 2) -> GridMap:
    """Parse the text format. Raises :class:`MapError` naming the line and column of any fault."""
    lines = text.splitlines()
    if "---" in (ln.strip() for ln in lines):
        sep = [ln.strip() for ln in lines].index("---")
        meta, body, first_line = _parse_header(source, lines[:sep]), lines[sep + 1:], sep + 2
    else:
        meta, body, first_line = {}, lines, 1
    while body and not body[-1].strip():
        body = body[:-1]
    if not body:
        raise MapError(source, "the map has no grid rows")
    width = len(body[0].rstrip("\n\r"))
    if width == 0:
        raise MapError(source, "the first grid row is empty", line=first_line, row=0)
    step = meta.get("height_step", DEFAULT_HEIGHT_STEP)
    building = meta.get("building_height", DEFAULT_BUILDING_HEIGHT)
    h = len(body)
    layers = np.zeros((4, h, width), dtype=bool)
    heights = np.zeros((h, width), dtype=np.float32)
    for r, row in enumerate(body):
        row = row.rstrip("\r")
        if len(row) != width:
            raise MapError(source, f"ragged row: {len(row)} cells where the first row has {width}",
                           line=first_line + r, row=r)
        for c, ch in enumerate(row):
            if ch.isdigit() and ch != "0":
                layers[0, r, c] = True
                heights[r, c] = int(ch) * step
            elif ch in LEGEND:
                layers[:, r, c] = LEGEND[ch]
                if ch in "#X":
                    heights[r, c] = building
            else:
                raise MapError(source, f"unknown character {ch!r} (expected one of '{VALID_CHARS}')",
                               line=first_line + r, row=r, col=c)
    gmap = GridMap(
        name=str(meta.get("name", Path(source).stem)), obstacle=layers[0], nfz=layers[1],
        landing=layers[2], target=layers[3], heights=heights,
        cell_size=float(meta.get("cell_size", DEFAULT_CELL_SIZE)), source=source,
    )
    if validate:
        validate_map(gmap, sensor_half_size=sensor_half_size, line_offset=first_line)
    return gmap


def validate_map(gmap: GridMap, *, sensor_half_size: int = 2, line_offset: int | None = None) -> None:
    """Raise :class:`MapError` for a map the task cannot use. Nothing is silently fixed."""
    from hrgl_bench.envs.visibility import seeable_cells

    src = gmap.source

    def where(r: int) -> int | None:
        return None if line_offset is None else line_offset + r

    if gmap.obstacle.ndim != 2 or min(gmap.shape) == 0:
        raise MapError(src, f"the map must be a non-empty 2-D grid, got shape {gmap.obstacle.shape}")
    def reject_cells(bad: np.ndarray, message: str) -> None:
        """Raise for the first (row-major) cell of ``bad``, if any."""
        if bad.any():
            r, c = map(int, np.argwhere(bad)[0])
            raise MapError(src, message, line=where(r), row=r, col=c)

    if not gmap.landing.any():
        raise MapError(src, "the map has no landing zone ('L' or 'l')")
    reject_cells(gmap.landing & gmap.blocked, "a landing zone lies on an obstacle or no-fly zone")
    if not gmap.target.any():
        raise MapError(src, "the map has no target cells ('T', 'n' or 'l')")
    reject_cells(gmap.target & gmap.obstacle, "a target lies on an obstacle")
    unseen = gmap.target & ~seeable_cells(gmap, sensor_half_size)
    reject_cells(unseen, f"{int(unseen.sum())} target cell(s) cannot be seen from any cell reachable from a "
                 f"landing zone with sensor half-size {sensor_half_size}; the first")


def load_map_file(path: str | Path, *, sensor_half_size: int = 2) -> GridMap:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapError(str(path), "file not found") from None
    except UnicodeDecodeError as exc:
        raise MapError(str(path), f"not a UTF-8 text map ({exc.reason})") from None
    if path.suffix.lower() == ".png":
        raise MapError(str(path), "PNG maps are loaded with load_png_map(path, target_png)")
    return parse_map_text(text, str(path), sensor_half_size=sensor_half_size)


def shipped_map_path(name: str) -> Path:
    key = name.lower()
    if key not in SHIPPED_MAPS:
        raise MapError(name, f"unknown map name '{name}' (shipped maps: {', '.join(SHIPPED_MAPS)}; "
                       "or pass a path to a .txt map)")
    return Path(str(resources.files("hrgl_bench.assets").joinpath(f"maps/{key}.txt")))


def load_map(name_or_path: str | Path | GridMap, *, sensor_half_size: int = 2) -> GridMap:
    """A shipped map by name (``"urban"``), a ``.txt`` file, or a ready :class:`GridMap`."""
    if isinstance(name_or_path, GridMap):
        return name_or_path
    text = str(name_or_path)
    if text.lower() in SHIPPED_MAPS:
        return load_map_file(shipped_map_path(text), sensor_half_size=sensor_half_size)
    if text.lower().startswith("generated:"):
        from hrgl_bench.envs.generator import generate_map_from_spec

        return generate_map_from_spec(text)
    path = Path(text)
    if path.suffix == "" and not path.exists():
        shipped_map_path(text)  # raises the "unknown map name" error listing shipped maps
    return load_map_file(path, sensor_half_size=sensor_half_size)


def _png_rgb(path: Path, source: str) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            if img.mode not in ("RGB", "RGBA", "P", "L", "1"):
                raise MapError(source, f"unusable PNG mode '{img.mode}' (expected RGB, RGBA, palette or greyscale)")
            return np.asarray(img.convert("RGB"))
    except FileNotFoundError:
        raise MapError(source, "file not found") from None
    except UnidentifiedImageError:
        raise MapError(source, "not a readable image file") from None


def load_png_map(path: str | Path, target_png: str | Path | None = None, *, name: str | None = None,
                 cell_size: float = DEFAULT_CELL_SIZE, building_height: float = DEFAULT_BUILDING_HEIGHT,
                 sensor_half_size: int = 2, validate: bool = True) -> GridMap:
    """Import a uavSim-style RGB map PNG, with an optional white-on-black target PNG."""
    path = Path(path)
    rgb = _png_rgb(path, str(path)) > 127
    red, green, blue = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    obstacle = green & ~blue
    nfz = red & ~blue
    landing = blue & ~red & ~green
    if target_png is None:
        target = np.zeros_like(obstacle)
    else:
        tpath = Path(target_png)
        trgb = _png_rgb(tpath, str(tpath))
        if trgb.shape[:2] != rgb.shape[:2]:
            raise MapError(str(tpath), f"target PNG is {trgb.shape[1]}x{trgb.shape[0]} but the map PNG "
                           f"{path.name} is {rgb.shape[1]}x{rgb.shape[0]}")
        target = (trgb > 127).all(axis=-1)
        on_obstacle = target & obstacle
        if on_obstacle.any():
            r, c = map(int, np.argwhere(on_obstacle)[0])
            raise MapError(str(tpath), "a target pixel lies on an obstacle of the map PNG", row=r, col=c)
    heights = np.where(obstacle, np.float32(building_height), np.float32(0.0)).astype(np.float32)
    gmap = GridMap(name=name or path.stem, obstacle=obstacle, nfz=nfz, landing=landing, target=target,
                   heights=heights, cell_size=cell_size, source=str(path))
    if validate:
        validate_map(gmap, sensor_half_size=sensor_half_size)
    return gmap
