"""Import of uavSim's map and target PNGs, by uavSim's own rules.

One pixel is one cell. Each colour channel is a flag that is set when it is **non-zero** (so 0/1 and 0/255
encodings and faint pixels such as (1, 1, 0) read as uavSim reads them):

=============  =====================================================  ==========================
colour         uavSim meaning                                         here
=============  =====================================================  ==========================
black          free                                                   free
red (R)        no-fly zone: blocks flight                             NFZ
green (G)      obstacle that blocks sight but can be flown over       low building
yellow (R+G)   a building that blocks sight and flight                obstacle + NFZ (``X``)
blue (B)       start and landing zone                                 landing zone
=============  =====================================================  ==========================

Blue together with red or green (cyan, magenta, white, grey, ...) makes no sense (a landing zone on a
building or in an NFZ) and is rejected naming the pixel. Alpha is ignored, as uavSim ignores it. The map PNG
must be in colour (RGB, RGBA or palette); a greyscale image is rejected, since its channels cannot be told
apart.

A scenario's target PNG (same size; any mode) marks targets in any non-black colour (uavSim draws them
green). Targets on obstacles, low buildings included, are dropped as uavSim drops them, and listed in the
map's :class:`~hrgl_bench.maps.gridmap.MapReport`, as are kept targets that no reachable cell can see (uavSim
keeps and scores those). Without a target PNG the map has no targets of its own: use it with random targets.
"""

from __future__ import annotations

import warnings
import zlib
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from hrgl_bench.maps.gridmap import (
    DEFAULT_BUILDING_HEIGHT,
    DEFAULT_CELL_SIZE,
    DEFAULT_LOW_BUILDING_HEIGHT,
    DEFAULT_SENSOR_HALF_SIZE,
    GridMap,
    MapError,
    MapReport,
    format_cells,
)
from hrgl_bench.maps.validation import MapChecks, validate_map
from hrgl_bench.maps.visibility import seeable_cells

COLOUR_MODES = ("RGB", "RGBA", "P", "PA")
TARGET_MODES = (*COLOUR_MODES, "L", "LA", "1", "I", "I;16", "F")
TARGET_SUFFIX = "_target.png"


class MapImportWarning(UserWarning):
    """An imported map lost or kept something a user should know about (see ``GridMap.report``)."""


def _read_pixels(path: Path, role: str, modes: tuple[str, ...]) -> np.ndarray:
    """``(H, W, C)`` pixel values of a PNG; any fault becomes a :class:`MapError` naming the file."""
    source = str(path)
    if path.is_dir():
        raise MapError(source, "is a directory, not a PNG file")
    try:
        with Image.open(path) as img:
            if img.format != "PNG":
                raise MapError(source, f"is a {img.format} image; uavSim {role}s are PNG files")
            if img.mode not in modes:
                kind = "greyscale " if img.mode in TARGET_MODES else ""
                raise MapError(source, f"unusable {kind}PNG mode '{img.mode}' for a {role} (expected one of "
                               f"{', '.join(modes)}): uavSim reads red, green and blue as separate flags")
            img.load()
            if img.mode in ("P", "PA"):
                img = img.convert("RGBA" if img.mode == "PA" else "RGB")
            pixels = np.asarray(img)
    except FileNotFoundError:
        raise MapError(source, "file not found") from None
    except UnidentifiedImageError:
        raise MapError(source, "not a readable image file") from None
    except MapError:
        raise
    except (OSError, SyntaxError, ValueError, EOFError, zlib.error, Image.DecompressionBombError) as exc:
        raise MapError(source, f"cannot read the PNG ({type(exc).__name__}: {exc})") from None
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if min(pixels.shape[:2]) == 0:
        raise MapError(source, f"the {role} PNG has no pixels")
    return pixels


def _colour_flags(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """uavSim's three flags (red = NFZ, green = obstacle, blue = landing), each set when non-zero."""
    rgb = _read_pixels(path, "map", COLOUR_MODES)[..., :3]
    red, green, blue = (rgb[..., k] != 0 for k in range(3))
    bad = blue & (red | green)
    if bad.any():
        r, c = map(int, np.argwhere(bad)[0])
        others = " and ".join(n for n, f in (("red (no-fly zone)", red[r, c]), ("green (obstacle)", green[r, c])) if f)
        raise MapError(str(path), f"pixel (x={c}, y={r}) has colour {tuple(int(v) for v in rgb[r, c])}: blue (landing "
                       f"zone) with {others} makes no sense; {int(bad.sum())} such pixel(s): "
                       f"{format_cells(np.argwhere(bad))}", row=r, col=c)
    return red, green, blue


def _target_flags(path: Path, shape: tuple[int, int], map_path: Path) -> np.ndarray:
    pixels = _read_pixels(path, "target", TARGET_MODES)
    if pixels.shape[:2] != shape:
        raise MapError(str(path), f"target PNG is {pixels.shape[1]}x{pixels.shape[0]} but the map PNG "
                       f"{map_path.name} is {shape[1]}x{shape[0]}")
    colour = pixels[..., :3] if pixels.shape[-1] >= 3 else pixels[..., :1]
    return (colour != 0).any(axis=-1)


def target_png_beside(path: Path) -> Path | None:
    """``<stem>_target.png`` next to a map PNG, if it exists."""
    candidate = path.with_name(path.stem + TARGET_SUFFIX)
    return candidate if candidate.is_file() else None


def load_png_map(path: str | Path, target_png: str | Path | None = None, *, name: str | None = None,
                 cell_size: float = DEFAULT_CELL_SIZE, building_height: float = DEFAULT_BUILDING_HEIGHT,
                 low_building_height: float = DEFAULT_LOW_BUILDING_HEIGHT,
                 sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE,
                 validate: bool = True, checks: MapChecks | None = None) -> GridMap:
    """Import a uavSim map PNG and its targets (``target_png``, else ``<stem>_target.png`` beside it, else none).

    What the import dropped or kept against our own rules is in ``result.report`` and raised as a
    :class:`MapImportWarning`.
    """
    path = Path(path)
    checks = checks or MapChecks(sensor_half_size=sensor_half_size)
    red, green, blue = _colour_flags(path)
    tpath = Path(target_png) if target_png is not None else target_png_beside(path)
    targets = np.zeros_like(red) if tpath is None else _target_flags(tpath, red.shape, path)
    dropped = targets & green
    target = targets & ~green
    low = green & ~red
    heights = np.where(low, np.float32(low_building_height),
                       np.where(green, np.float32(building_height), np.float32(0.0))).astype(np.float32)
    gmap = GridMap(name=name or path.stem, obstacle=green, nfz=red, landing=blue, target=target, heights=heights,
                   low=low, cell_size=cell_size, source=str(path), origin="uavsim")
    if tpath is not None and checks.require_targets and not target.any():
        why = f" (all {int(dropped.sum())} lie on obstacles, which uavSim drops)" if dropped.any() else ""
        raise MapError(str(tpath), f"the target PNG marks no target pixel{why}; any non-black pixel is a target")
    unseen = np.zeros_like(target)
    if validate:
        validate_map(gmap, checks=checks)
        unseen = target & ~seeable_cells(gmap, checks.sensor_half_size, checks.line_of_sight)
    report = MapReport(dropped_targets=tuple(map(tuple, np.argwhere(dropped).tolist())),
                       unseeable_targets=tuple(map(tuple, np.argwhere(unseen).tolist())))
    object.__setattr__(gmap, "report", report)
    _warn(gmap, tpath)
    return gmap


def _warn(gmap: GridMap, tpath: Path | None) -> None:
    report = gmap.report
    if report.dropped_targets:
        warnings.warn(f"{tpath}: dropped {len(report.dropped_targets)} target pixel(s) on obstacles, as uavSim "
                      f"does: {format_cells(report.dropped_targets)}", MapImportWarning, stacklevel=3)
    if report.unseeable_targets:
        warnings.warn(f"{gmap.source}: {len(report.unseeable_targets)} target(s) cannot be seen from any reachable "
                      f"cell (kept, as uavSim keeps them; coverage cannot reach 100%): "
                      f"{format_cells(report.unseeable_targets)}", MapImportWarning, stacklevel=3)
