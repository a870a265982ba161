"""Is a map usable by a task: validation (nothing is silently fixed) and the report of a map for people.

A task's own demands come in as :class:`MapChecks`; what the task layer checks of its sizes and memory
arrives as the ``fits`` callable, so that this package never imports the task modules above it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hrgl_bench.maps.graph import map_components, reachable_cells
from hrgl_bench.maps.gridmap import DEFAULT_LINE_OF_SIGHT, DEFAULT_SENSOR_HALF_SIZE, GridMap, MapError, format_cells
from hrgl_bench.maps.visibility import seeable_cells

FitCheck = Callable[[tuple[int, int], str], None]
"""``fits(shape, source)`` raises :class:`MapError` when a task could not be built on a map of ``shape``."""


@dataclass(frozen=True)
class MapChecks:
    """What a task needs of its map, beyond the map's own consistency."""

    sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE
    line_of_sight: str = DEFAULT_LINE_OF_SIGHT
    require_targets: bool = True
    """False when targets are regenerated every episode: the map's own may be absent."""
    start_cell: tuple[int, int] | None = None
    fits: FitCheck | None = None
    """The task's check of its sizes and memory against the map's shape (``hrgl_bench.envs.task_map`` supplies
    it), run before anything the size of the map times the footprint is built."""


def _legend_hint(gmap: GridMap, kind: str) -> str:
    """How a cell kind is written in the map's own format, for error messages."""
    if gmap.origin == "uavsim":
        return {"landing": "blue pixels", "target": "non-black pixels of the target PNG"}[kind]
    if gmap.origin == "text":
        return {"landing": "'L' or 'l'", "target": "'T', 'n' or 'l'"}[kind]
    return {"landing": "landing cells", "target": "target cells"}[kind]


def validate_map(gmap: GridMap, *, sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE, line_offset: int | None = None,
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
    if checks.fits is not None:
        checks.fits(gmap.shape, src)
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
    return seeable_cells(gmap, checks.sensor_half_size, checks.line_of_sight)


def _check_reachability(gmap: GridMap, checks: MapChecks, reject_cells) -> None:
    """Every landing cell (and the start) lies in one flyable part, and that part holds more than pads."""
    labels, _ = map_components(gmap)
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


def describe_map(gmap: GridMap, sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE,
                 line_of_sight: str = DEFAULT_LINE_OF_SIGHT) -> dict:
    """Counts of every cell kind, the reachable area and what the importer dropped, for people."""
    labels, count = map_components(gmap)
    reachable = reachable_cells(gmap)
    landing_parts = set(np.unique(labels[gmap.landing]).tolist())
    cut_off = [p for p in range(1, count + 1) if p not in landing_parts]
    seen = _seeable(gmap, MapChecks(sensor_half_size, line_of_sight))
    return {
        "name": gmap.name, "size": f"{gmap.shape[0]}x{gmap.shape[1]}",
        "obstacle": int((gmap.obstacle & ~gmap.low).sum()), "low_building": int(gmap.low.sum()),
        "nfz": int(gmap.nfz.sum()), "landing": int(gmap.landing.sum()), "targets": int(gmap.target.sum()),
        "dropped_targets": len(gmap.report.dropped_targets), "reachable": int(reachable.sum()),
        "cut_off_parts": len(cut_off), "cut_off_cells": int(np.isin(labels, cut_off).sum()),
        "unseeable_targets": int((gmap.target & ~seen).sum()),
    }


def _cut_off_text(parts: int, cells: int) -> str:
    if parts == 0:
        return "every flyable cell can be reached from a landing zone"
    return f"{parts} part(s) of {cells} flyable cell(s) cannot be reached from a landing zone"


def format_report(gmap: GridMap, sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE,
                  line_of_sight: str = DEFAULT_LINE_OF_SIGHT) -> str:
    """A few lines for the command line: counts, reachability and everything the importer dropped."""
    d = describe_map(gmap, sensor_half_size, line_of_sight)
    lines = [f"map {d['name']} {d['size']} ({gmap.source})",
             f"  obstacles {d['obstacle']}  low buildings {d['low_building']}  no-fly {d['nfz']}  "
             f"landing {d['landing']}  targets {d['targets']}",
             f"  reachable cells {d['reachable']}; " + _cut_off_text(d['cut_off_parts'], d['cut_off_cells'])]
    if gmap.report.dropped_targets:
        lines.append(f"  dropped {len(gmap.report.dropped_targets)} target pixel(s) on obstacles (uavSim's rule): "
                     f"{format_cells(gmap.report.dropped_targets)}")
    if d["unseeable_targets"]:
        unseen = np.argwhere(gmap.target & ~_seeable(gmap, MapChecks(sensor_half_size, line_of_sight)))
        lines.append(f"  {d['unseeable_targets']} target(s) no reachable cell sees (kept, as uavSim does): "
                     f"{format_cells(unseen)}")
    return "\n".join(lines)
