"""Top-down RGB pictures of a map, its coverage state and a flight, drawn with Pillow.

Rows run top to bottom and columns left to right, exactly as in the text format, so north (row - 1)
is up. Positions are ``(row, col)`` pairs; a 1-D integer array of a trajectory is read as flat
indices ``row * width + col``, the form the environment stores.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from hrgl_bench.maps.gridmap import GridMap, cell_of
from hrgl_bench.maps.loader import load_map
from hrgl_bench.maps.shipped import SHIPPED_MAPS
from hrgl_bench.storage import atomic_write

FREE_RGB = np.array([222, 222, 222], dtype=np.float32)
LANDING_RGB = np.array([70, 130, 225], dtype=np.float32)
TARGET_RGB = np.array([250, 212, 40], dtype=np.float32)
COVERED_RGB = np.array([120, 200, 110], dtype=np.float32)
NFZ_RGB = np.array([225, 40, 40], dtype=np.float32)
# Obstacle grey runs from LOW (lowest building) to HIGH (tallest) so tall towers read as darkest.
OBSTACLE_GREY_LOW, OBSTACLE_GREY_HIGH = 150.0, 45.0
NFZ_TINT = 0.45
GRID_RGB = (170, 170, 170)
TRAJECTORY_RGB = (160, 30, 170)
UAV_FILL_RGB = (255, 120, 0)
FOOTPRINT_RGB = (20, 20, 120)
TITLE_BG_RGB = (255, 255, 255)
TITLE_FG_RGB = (0, 0, 0)
TITLE_PX = 18
MIN_GRID_PX = 5
LEGEND_ROW_PX = 14
LEGEND_SWATCH_PX = 10
LEGEND_GAP_PX = 10

Position = tuple[int, int]


def _obstacle_grey(gmap: GridMap) -> np.ndarray:
    """``(H, W)`` grey level of each obstacle cell, darker for taller buildings."""
    heights = gmap.heights[gmap.obstacle]
    if heights.size == 0:
        return np.full(gmap.shape, OBSTACLE_GREY_LOW, dtype=np.float32)
    lo, hi = float(heights.min()), float(heights.max())
    # A map with one building height gets the middle grey rather than a divide by zero.
    scale = (gmap.heights - lo) / (hi - lo) if hi > lo else np.full(gmap.shape, 0.5, dtype=np.float32)
    return OBSTACLE_GREY_LOW + np.clip(scale, 0.0, 1.0) * (OBSTACLE_GREY_HIGH - OBSTACLE_GREY_LOW)


def cell_colours(gmap: GridMap, uncovered: np.ndarray | None = None,
                 targets: np.ndarray | None = None) -> np.ndarray:
    """``(H, W, 3)`` uint8 colour of every cell, one pixel per cell.

    ``targets`` defaults to the map's own layer. With ``uncovered`` given, targets outside it are
    drawn as covered; without it every target is drawn uncovered, as at the start of an episode.
    """
    target = gmap.target if targets is None else targets
    colours = np.broadcast_to(FREE_RGB, (*gmap.shape, 3)).copy()
    grey = _obstacle_grey(gmap)
    colours[gmap.obstacle] = np.repeat(grey[gmap.obstacle][:, None], 3, axis=1)
    remaining = target if uncovered is None else target & uncovered
    covered = target & ~remaining
    colours[remaining] = TARGET_RGB
    colours[covered] = COVERED_RGB
    # Landing stays recognisable under a target ('l'): a target on a pad is shown by the pad's inset.
    colours[gmap.landing] = LANDING_RGB
    colours[gmap.nfz] = (1.0 - NFZ_TINT) * colours[gmap.nfz] + NFZ_TINT * NFZ_RGB
    return np.clip(np.rint(colours), 0, 255).astype(np.uint8)


def _cell_box(row: int, col: int, cell_px: int, top: int, inset: int = 0) -> tuple[int, int, int, int]:
    y0, x0 = top + row * cell_px, col * cell_px
    return x0 + inset, y0 + inset, x0 + cell_px - 1 - inset, y0 + cell_px - 1 - inset


def _cell_centre(row: float, col: float, cell_px: int, top: int) -> tuple[float, float]:
    return (col + 0.5) * cell_px - 0.5, top + (row + 0.5) * cell_px - 0.5


def _draw_landing_targets(draw: ImageDraw.ImageDraw, gmap: GridMap, target: np.ndarray,
                          remaining: np.ndarray, cell_px: int, top: int) -> None:
    """Mark targets lying on landing pads with a small inset square in the target colour."""
    inset = max(1, cell_px // 4)
    for r, c in np.argwhere(gmap.landing & target):
        colour = TARGET_RGB if remaining[r, c] else COVERED_RGB
        draw.rectangle(_cell_box(int(r), int(c), cell_px, top, inset), fill=tuple(int(v) for v in colour))


def _draw_grid(draw: ImageDraw.ImageDraw, shape: tuple[int, int], cell_px: int, top: int) -> None:
    h, w = shape
    for r in range(h + 1):
        y = top + min(r * cell_px, h * cell_px - 1)
        draw.line([(0, y), (w * cell_px - 1, y)], fill=GRID_RGB)
    for c in range(w + 1):
        x = min(c * cell_px, w * cell_px - 1)
        draw.line([(x, top), (x, top + h * cell_px - 1)], fill=GRID_RGB)


def _trajectory_points(trajectory: Sequence[Position] | np.ndarray, width: int) -> list[Position]:
    arr = np.asarray(trajectory, dtype=np.int64)
    if arr.size == 0:
        return []
    if arr.ndim == 1:
        rows, cols = cell_of(arr, width)
        arr = np.stack([rows, cols], axis=1)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"trajectory must be (row, col) pairs or flat indices, got shape {arr.shape}")
    return [(int(r), int(c)) for r, c in arr]


def _draw_trajectory(draw: ImageDraw.ImageDraw, points: list[Position], cell_px: int, top: int) -> None:
    centres = [_cell_centre(r, c, cell_px, top) for r, c in points]
    line_px = max(1, cell_px // 6)
    if len(centres) >= 2:
        draw.line(centres, fill=TRAJECTORY_RGB, width=line_px, joint="curve")
    # A dot at the start shows where the flight began even when it doubles back over itself.
    radius = max(1.0, cell_px / 6)
    x, y = centres[0]
    draw.ellipse([x - radius, y - radius, x + radius, y + radius], fill=TRAJECTORY_RGB)


def _draw_footprint(draw: ImageDraw.ImageDraw, position: Position, half: int, shape: tuple[int, int],
                    cell_px: int, top: int) -> None:
    """Outline the camera footprint, clipped at the map border like the sensor itself."""
    h, w = shape
    r, c = position
    r0, r1 = max(0, r - half), min(h - 1, r + half)
    c0, c1 = max(0, c - half), min(w - 1, c + half)
    x0, y0, _, _ = _cell_box(r0, c0, cell_px, top)
    _, _, x1, y1 = _cell_box(r1, c1, cell_px, top)
    draw.rectangle([x0, y0, x1, y1], outline=FOOTPRINT_RGB, width=max(1, cell_px // 8))


def _draw_uav(draw: ImageDraw.ImageDraw, position: Position, cell_px: int, top: int) -> None:
    x, y = _cell_centre(*position, cell_px, top)
    radius = max(1.5, cell_px * 0.35)
    draw.ellipse([x - radius, y - radius, x + radius, y + radius], fill=UAV_FILL_RGB,
                 outline=(0, 0, 0), width=max(1, cell_px // 10))


def _draw_title(draw: ImageDraw.ImageDraw, title: str) -> None:
    font = ImageFont.load_default()
    draw.text((4, 3), title, fill=TITLE_FG_RGB, font=font)


@dataclass(frozen=True)
class LegendEntry:
    """One item of a picture's colour legend: a swatch drawn as ``shape`` in ``colour``, and its label."""

    label: str
    colour: tuple[int, int, int]
    shape: str = "square"
    """``square`` (a cell colour), ``line``, ``dot``, ``outline``, ``ring`` or ``diamond``."""


def _rgb(colour: np.ndarray) -> tuple[int, int, int]:
    return tuple(int(v) for v in colour)


def map_legend(gmap: GridMap, *, covered: bool, trajectory: bool, uav: bool, footprint: bool) -> list[LegendEntry]:
    """The legend of what :func:`render_map_rgb` draws: the map's cell kinds (those it has), then the flight's marks."""
    mid_grey = (OBSTACLE_GREY_LOW + OBSTACLE_GREY_HIGH) / 2
    entries = [LegendEntry("free", _rgb(FREE_RGB)),
               LegendEntry("building (darker: taller)", _rgb(np.full(3, mid_grey)))]
    if gmap.nfz.any():
        entries.append(LegendEntry("no-fly zone", _rgb((1.0 - NFZ_TINT) * FREE_RGB + NFZ_TINT * NFZ_RGB)))
    entries.append(LegendEntry("landing zone", _rgb(LANDING_RGB)))
    entries.append(LegendEntry("target", _rgb(TARGET_RGB)))
    if covered:
        entries.append(LegendEntry("covered target", _rgb(COVERED_RGB)))
    if trajectory:
        entries.append(LegendEntry("path (dot: start)", TRAJECTORY_RGB, "line"))
    if uav:
        entries.append(LegendEntry("UAV", UAV_FILL_RGB, "dot"))
    if footprint:
        entries.append(LegendEntry("camera footprint", FOOTPRINT_RGB, "outline"))
    return entries


def _legend_rows(entries: Sequence[LegendEntry], width: int, font) -> list[list[tuple[LegendEntry, int]]]:
    """The entries wrapped into rows that fit ``width`` pixels, each with its x offset."""
    rows: list[list[tuple[LegendEntry, int]]] = [[]]
    x = 4
    for entry in entries:
        span = LEGEND_SWATCH_PX + 4 + int(font.getlength(entry.label))
        if rows[-1] and x + span > width - 4:
            rows.append([])
            x = 4
        rows[-1].append((entry, x))
        x += span + LEGEND_GAP_PX
    return rows


def _draw_swatch(draw: ImageDraw.ImageDraw, entry: LegendEntry, x: int, y: int) -> None:
    s = LEGEND_SWATCH_PX
    box = [x, y, x + s - 1, y + s - 1]
    if entry.shape == "square":
        draw.rectangle(box, fill=entry.colour, outline=GRID_RGB)
    elif entry.shape == "line":
        draw.line([(x, y + s // 2), (x + s - 1, y + s // 2)], fill=entry.colour, width=2)
    elif entry.shape == "dot":
        draw.ellipse(box, fill=entry.colour, outline=(0, 0, 0))
    elif entry.shape == "outline":
        draw.rectangle(box, outline=entry.colour, width=2)
    elif entry.shape == "ring":
        draw.ellipse(box, outline=entry.colour, width=2)
    elif entry.shape == "diamond":
        draw.polygon([(x + s / 2, y), (x + s - 1, y + s / 2), (x + s / 2, y + s - 1), (x, y + s / 2)],
                     fill=entry.colour)
    else:
        raise ValueError(f"unknown legend swatch shape {entry.shape!r}")


def add_legend(rgb: np.ndarray, entries: Sequence[LegendEntry]) -> np.ndarray:
    """``rgb`` with a white band below it holding the colour legend, its entries wrapped to the image's width (so
    every frame of one video gets the same band)."""
    font = ImageFont.load_default()
    rows = _legend_rows(entries, rgb.shape[1], font)
    band = len(rows) * LEGEND_ROW_PX + 4
    canvas = np.full((rgb.shape[0] + band, rgb.shape[1], 3), TITLE_BG_RGB, dtype=np.uint8)
    canvas[:rgb.shape[0]] = rgb
    img = Image.fromarray(canvas)
    draw = ImageDraw.Draw(img)
    for i, row in enumerate(rows):
        y = rgb.shape[0] + 3 + i * LEGEND_ROW_PX
        for entry, x in row:
            _draw_swatch(draw, entry, x, y)
            draw.text((x + LEGEND_SWATCH_PX + 4, y - 1), entry.label, fill=TITLE_FG_RGB, font=font)
    return np.asarray(img, dtype=np.uint8).copy()


def _check_layer(layer: np.ndarray | None, shape: tuple[int, int], what: str) -> np.ndarray | None:
    if layer is None:
        return None
    arr = np.asarray(layer, dtype=bool)
    if arr.shape != shape:
        raise ValueError(f"{what} has shape {arr.shape}, the map {shape}")
    return arr


def _check_position(position: Position, shape: tuple[int, int]) -> Position:
    r, c = int(position[0]), int(position[1])
    if not (0 <= r < shape[0] and 0 <= c < shape[1]):
        raise ValueError(f"position {position} lies outside the {shape[0]}x{shape[1]} map")
    return r, c


def render_map_rgb(gmap: GridMap, *, uncovered: np.ndarray | None = None,
                   position: Position | None = None,
                   trajectory: Sequence[Position] | np.ndarray | None = None,
                   footprint_half_size: int | None = None, cell_px: int = 16,
                   title: str | None = None, targets: np.ndarray | None = None, legend: bool = False,
                   legend_extra: Sequence[LegendEntry] = ()) -> np.ndarray:
    """Draw the map as a ``uint8`` image of ``H*cell_px`` by ``W*cell_px`` pixels (RGB).

    A ``title`` adds a white band of ``TITLE_PX`` pixels above the map; ``legend`` a band below it naming every
    colour drawn (:func:`map_legend`, then ``legend_extra``, what a caller draws on top). The footprint outline is
    drawn around ``position`` and needs both ``position`` and ``footprint_half_size``. ``targets``
    is the episode's target layer when it is not the map's own (random targets per episode).
    """
    if cell_px < 1:
        raise ValueError(f"cell_px must be >= 1, got {cell_px}")
    h, w = gmap.shape
    uncovered = _check_layer(uncovered, gmap.shape, "uncovered")
    target = gmap.target if targets is None else _check_layer(targets, gmap.shape, "targets")
    top = TITLE_PX if title else 0
    cells = cell_colours(gmap, uncovered, target)
    body = np.repeat(np.repeat(cells, cell_px, axis=0), cell_px, axis=1)
    canvas = np.empty((top + h * cell_px, w * cell_px, 3), dtype=np.uint8)
    canvas[:top] = TITLE_BG_RGB
    canvas[top:] = body
    img = Image.fromarray(canvas)
    draw = ImageDraw.Draw(img)
    remaining = target if uncovered is None else target & uncovered
    _draw_landing_targets(draw, gmap, target, remaining, cell_px, top)
    if cell_px >= MIN_GRID_PX:
        _draw_grid(draw, gmap.shape, cell_px, top)
    if trajectory is not None:
        points = [_check_position(p, gmap.shape) for p in _trajectory_points(trajectory, w)]
        if points:
            _draw_trajectory(draw, points, cell_px, top)
    if position is not None:
        pos = _check_position(position, gmap.shape)
        if footprint_half_size is not None:
            _draw_footprint(draw, pos, footprint_half_size, gmap.shape, cell_px, top)
        _draw_uav(draw, pos, cell_px, top)
    if title:
        _draw_title(draw, title)
    rgb = np.asarray(img, dtype=np.uint8).copy()
    if not legend:
        return rgb
    entries = map_legend(gmap, covered=uncovered is not None, trajectory=trajectory is not None,
                         uav=position is not None, footprint=position is not None and footprint_half_size is not None)
    return add_legend(rgb, [*entries, *legend_extra])


def save_png(rgb: np.ndarray, path: str | Path) -> Path:
    """Write an ``(H, W, 3)`` uint8 image as PNG, creating parent folders."""
    arr = np.asarray(rgb)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got {arr.dtype} {arr.shape}")
    return atomic_write(path, lambda handle: Image.fromarray(arr).save(handle, format="PNG", optimize=True))


def _gallery_title(gmap: GridMap) -> str:
    # Short enough for the 18-column map at the gallery's cell size (about 6 px per character).
    h, w = gmap.shape
    return f"{gmap.name} {h}x{w}"


def render_map_gallery(out_dir: str | Path = "docs/figures/maps", *, cell_px: int = 12) -> list[Path]:
    """Write ``<out_dir>/<name>.png`` for every shipped map and return the paths."""
    paths = []
    for name in SHIPPED_MAPS:
        gmap = load_map(name)
        rgb = render_map_rgb(gmap, cell_px=cell_px, title=_gallery_title(gmap), legend=True)
        paths.append(save_png(rgb, Path(out_dir) / f"{name}.png"))
    return paths
