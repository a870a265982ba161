"""A map named by a string: a shipped name, a ``.txt`` or uavSim ``.png`` file, or a ``generated:`` spec.

The top of the maps package: it reads and validates the text format, and hands PNGs to the importer and
specs to the generator. The shipped maps are listed by :mod:`hrgl_bench.maps.shipped`.
"""

from __future__ import annotations

from pathlib import Path

from hrgl_bench.maps.generator import generate_map_from_spec
from hrgl_bench.maps.gridmap import DEFAULT_SENSOR_HALF_SIZE, GridMap, MapError, parse_grid_text
from hrgl_bench.maps.shipped import SHIPPED_MAPS, shipped_map_path
from hrgl_bench.maps.uavsim_png import load_png_map
from hrgl_bench.maps.validation import MapChecks, validate_map


def parse_map_text(text: str, source: str = "<string>", *, validate: bool = True,
                   sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE, checks: MapChecks | None = None) -> GridMap:
    """Parse the text format and validate the map. Raises :class:`MapError` naming the line and column of any
    fault."""
    gmap, first_line = parse_grid_text(text, source)
    if validate:
        validate_map(gmap, sensor_half_size=sensor_half_size, line_offset=first_line, checks=checks)
    return gmap


def load_map_file(path: str | Path, *, sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE,
                  checks: MapChecks | None = None) -> GridMap:
    """A ``.txt`` map file."""
    path = Path(path)
    if path.suffix.lower() == ".png":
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


def load_map(name_or_path: str | Path | GridMap, *, sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE,
             target_map: str | Path | None = None, checks: MapChecks | None = None) -> GridMap:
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
        return generate_map_from_spec(text)
    if path.suffix.lower() == ".png":
        return load_png_map(path, target_map, checks=checks)
    if path.suffix == "" and not path.exists():
        shipped_map_path(text)  # raises the "unknown map name" error listing shipped maps
    return load_map_file(path, checks=checks)
