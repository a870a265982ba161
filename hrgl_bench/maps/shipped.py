"""The shipped maps: every ``hrgl_bench/assets/maps/<name>.txt``, with the task presets its header gives.

Adding a map is adding its file: the registered environments (``hrgl_bench/GridCoverage-<Name>-v0`` and
the quadrotor's), ``load_map("<name>")``, the galleries and the benchmarks all list :data:`SHIPPED_MAPS`.
Its header must give ``global_pool`` and ``battery_range`` (see :mod:`hrgl_bench.maps.gridmap`), the defaults
of the task on that map; suites may override either. On the four maps of the paper g follows the paper (3 on
small maps, 5 on 50x50), and the battery ranges leave room for the paper's milestone step counts.

The maps are listed smallest first (by cells, then by name), the order of every table and gallery.
"""

from __future__ import annotations

from importlib import resources
from importlib.abc import Traversable
from pathlib import Path

from hrgl_bench.maps.gridmap import PRESET_KEYS, MapError, parse_grid_text, read_presets

_ASSETS = resources.files("hrgl_bench.assets").joinpath("maps")


def discover_maps(directory: Traversable | Path) -> dict[str, dict]:
    """``{name: presets}`` of every ``*.txt`` map in ``directory``, smallest map first."""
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
        found.append((gmap.num_cells, entry.name.removesuffix(".txt").lower(), presets))
    return {name: presets for _, name, presets in sorted(found, key=lambda item: item[:2])}


MAP_PRESETS: dict[str, dict] = discover_maps(_ASSETS)
"""Per shipped map, the :class:`~hrgl_bench.envs.config.TaskConfig` fields its header presets."""
SHIPPED_MAPS: tuple[str, ...] = tuple(MAP_PRESETS)


def shipped_map_path(name: str) -> Path:
    key = name.lower()
    if key not in SHIPPED_MAPS:
        raise MapError(name, f"unknown map name '{name}' (shipped maps: {', '.join(SHIPPED_MAPS)}; "
                       "or pass a path to a .txt or .png map)")
    return Path(str(_ASSETS.joinpath(f"{key}.txt")))
