"""The shipped maps: every ``hrgl_bench/assets/maps/<name>.txt``, with the task presets its header gives.

Adding a map is adding its file: the registered environments (``hrgl_bench/GridCoverage-<Name>-v0`` and
the quadrotor's), ``load_map("<name>")``, the galleries and the benchmarks all list :data:`SHIPPED_MAPS`.
Its header must give ``global_pool`` and ``battery_range`` (see :mod:`hrgl_bench.maps.gridmap`), the defaults
of the task on that map; suites may override either. On the four maps of the paper g follows the paper (3 on
small maps, 5 on 50x50), and the battery ranges leave room for the paper's milestone step counts.

The maps are listed smallest first (by cells, then by name), the order of every table and gallery.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from importlib.abc import Traversable
from pathlib import Path

from hrgl_bench.maps.gridmap import PRESET_KEYS, MapError, parse_grid_text, read_presets

_ASSETS = resources.files("hrgl_bench.assets").joinpath("maps")


def discover_maps(directory: Traversable | Path) -> dict[str, tuple[dict, tuple[int, int]]]:
    """``{name: (presets, (H, W))}`` of every ``*.txt`` map in ``directory``, smallest map first."""
    found = []
    for entry in directory.iterdir():
        if not entry.name.endswith(".txt"):
            continue
        text, source = entry.read_text(encoding="utf-8"), str(entry)
        presets = read_presets(text, source)
        missing = [key for key in PRESET_KEYS if key not in presets]
        if missing:
            raise MapError(source, f"a shipped map's header must give {', '.join(missing)} (its task presets)")
        gmap, _ = parse_grid_text(text, source)  # for its size; loading validates it
        found.append((gmap.num_cells, entry.name.removesuffix(".txt").lower(), presets, gmap.shape))
    return {name: (presets, shape) for _, name, presets, shape in sorted(found, key=lambda item: item[:2])}


_SHIPPED = discover_maps(_ASSETS)
MAP_PRESETS: dict[str, dict] = {name: presets for name, (presets, _) in _SHIPPED.items()}
"""Per shipped map, the :class:`~hrgl_bench.envs.config.TaskConfig` fields its header presets."""
MAP_SHAPES: dict[str, tuple[int, int]] = {name: shape for name, (_, shape) in _SHIPPED.items()}
"""Per shipped map, its (rows, cols)."""
SHIPPED_MAPS: tuple[str, ...] = tuple(MAP_PRESETS)


@dataclass(frozen=True)
class SizePreset:
    """The task preset of a map of one's own, taken from its size (:func:`preset_for_size`)."""

    global_pool: int
    battery_range: tuple[int, int]
    like: str
    """The shipped map it follows: the one nearest in size."""

    def describe(self) -> str:
        lo, hi = self.battery_range
        return (f"global_pool {self.global_pool}, battery_range {lo}-{hi} (from its size: {self.like}'s preset, "
                "the battery scaled by the ratio of the sides)")


def preset_for_size(shape: tuple[int, int]) -> SizePreset:
    """The preset of a map that is not shipped, from its size alone: that of the shipped map nearest in cell count
    (by ratio, so 40x40 follows 50x50 Mahan rather than 24x24 Industrial), with its ``global_pool`` (at most the
    map's longer side) and its ``battery_range`` scaled by the ratio of the two maps' sides, sqrt(cells / cells').
    On a map the size of a shipped one this is that map's own preset. What ``hrgl_bench/GridCoverage-v0`` uses."""
    cells = shape[0] * shape[1]
    like = min(MAP_SHAPES, key=lambda name: abs(math.log(cells / (MAP_SHAPES[name][0] * MAP_SHAPES[name][1]))))
    presets, (h, w) = MAP_PRESETS[like], MAP_SHAPES[like]
    scale = math.sqrt(cells / (h * w))
    lo, hi = (max(1, round(b * scale)) for b in presets["battery_range"])
    return SizePreset(min(int(presets["global_pool"]), max(shape)), (lo, hi), like)


def shipped_map_path(name: str) -> Path:
    key = name.lower()
    if key not in SHIPPED_MAPS:
        raise MapError(name, f"unknown map name '{name}' (shipped maps: {', '.join(SHIPPED_MAPS)}; "
                       "or pass a path to a .txt or .png map)")
    return Path(str(_ASSETS.joinpath(f"{key}.txt")))
