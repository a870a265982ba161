"""Seeded procedural city maps for generalisation suites, and per-episode random targets.

:func:`generate_city_map` lays out blocks separated by streets, fills the blocks with buildings of
varied heights, drops a few no-fly rectangles, places landing pads on free street cells and paints
target shapes on cells the UAV can see. Every returned map passes :func:`validate_map`: targets are
drawn only from cells that a reachable cell sees, and a landing cell always sees itself, so there is
always at least one candidate.

:func:`sample_targets` is the uavSim-style target generator the environment calls at each reset when
targets are not fixed: random rectangles and blobs covering a drawn fraction of the cells that could
hold a target.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields, replace

import numpy as np

from hrgl_bench.maps.graph import reachable_cells
from hrgl_bench.maps.gridmap import (
    DEFAULT_BUILDING_HEIGHT,
    DEFAULT_HEIGHT_STEP,
    DEFAULT_LINE_OF_SIGHT,
    DEFAULT_SENSOR_HALF_SIZE,
    GridMap,
    MapError,
    cell_of,
)
from hrgl_bench.maps.validation import validate_map
from hrgl_bench.maps.visibility import seeable_cells

MIN_SIDE = 4
# Shapes per sampled target layout; uavSim draws a handful of shapes per episode.
DEFAULT_TARGET_SHAPES = (3, 8)
# Cells per landing pad when the pad count is left to the generator (a 32x32 map gets one).
CELLS_PER_PAD = 1024
# A layout where fewer free cells than this are reachable is redrawn: most of the city would be dead.
MIN_REACHABLE_SHARE = 0.5
# How far an NFZ must stay from a landing pad, so a pad is never walled in by no-fly cells.
PAD_MARGIN = 1


@dataclass(frozen=True)
class CityGeneratorConfig:
    """Parameters of :func:`generate_city_map`. Ranges are inclusive ``(low, high)`` pairs."""

    block_size: tuple[int, int] = (4, 9)
    """Side of a city block, in cells, between two streets."""
    street_width: tuple[int, int] = (1, 2)
    """Width of a street in cells."""
    lot_size: tuple[int, int] = (2, 4)
    """Side of a building lot inside a block."""
    passage_probability: float = 0.3
    """Chance that two neighbouring lots are separated by a one-cell passage."""
    building_density: float = 0.75
    """Chance that a lot holds a building rather than a yard."""
    open_block_probability: float = 0.08
    """Chance that a whole block is left open (a park or a square)."""
    height_range: tuple[int, int] = (1, 9)
    """Building heights as digits of the text format, i.e. multiples of 5 m (4 is the 20 m default)."""
    nfz_count: tuple[int, int] = (1, 3)
    """Number of no-fly rectangles."""
    nfz_size: tuple[int, int] = (2, 6)
    """Side of a no-fly rectangle in cells."""
    target_shape_count: tuple[int, int] = (3, 6)
    """Number of target shapes (rectangles and blobs) painted on the map."""
    target_fraction: tuple[float, float] = (0.2, 0.45)
    """Share of the free (non-obstacle) cells that are targets."""
    landing_pad_size: int = 2
    """Side of a square landing pad; shrunk to 1 where no pad of this size fits."""
    landing_pad_count: int | None = None
    """Number of pads; None gives one per started 1024 cells."""
    cell_size: float = 10.0
    """Metres per cell."""
    sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE
    """Camera half-size the map is validated for: every target is seeable with it."""
    max_attempts: int = 8
    """Layouts drawn (with derived seeds) before the best one so far is returned."""

    def __post_init__(self) -> None:
        for name in ("block_size", "street_width", "lot_size", "height_range", "nfz_count", "nfz_size",
                     "target_shape_count"):
            lo, hi = getattr(self, name)
            _require(isinstance(lo, int | np.integer) and isinstance(hi, int | np.integer) and lo <= hi,
                     f"{name} must be an integer range (low, high) with low <= high, got {(lo, hi)}")
        _require(self.block_size[0] >= 1, f"block_size must be >= 1, got {self.block_size}")
        _require(self.street_width[0] >= 1, f"street_width must be >= 1, got {self.street_width}")
        _require(self.lot_size[0] >= 1, f"lot_size must be >= 1, got {self.lot_size}")
        _require(self.height_range[0] >= 1 and self.height_range[1] <= 9,
                 f"height_range digits must lie in 1..9, got {self.height_range}")
        _require(self.nfz_count[0] >= 0, f"nfz_count must be >= 0, got {self.nfz_count}")
        _require(self.nfz_size[0] >= 1, f"nfz_size must be >= 1, got {self.nfz_size}")
        _require(self.target_shape_count[0] >= 1, f"target_shape_count must be >= 1, got "
                 f"{self.target_shape_count}")
        lo, hi = self.target_fraction
        _require(0.0 < lo <= hi <= 1.0, f"target_fraction must satisfy 0 < low <= high <= 1, got "
                 f"{self.target_fraction}")
        for name in ("passage_probability", "building_density", "open_block_probability"):
            value = getattr(self, name)
            _require(0.0 <= value <= 1.0, f"{name} must lie in [0, 1], got {value}")
        _require(self.landing_pad_size >= 1, f"landing_pad_size must be >= 1, got {self.landing_pad_size}")
        _require(self.landing_pad_count is None or self.landing_pad_count >= 1,
                 f"landing_pad_count must be >= 1 or None, got {self.landing_pad_count}")
        _require(self.cell_size > 0, f"cell_size must be > 0, got {self.cell_size}")
        _require(self.sensor_half_size >= 0, f"sensor_half_size must be >= 0, got {self.sensor_half_size}")
        _require(self.max_attempts >= 1, f"max_attempts must be >= 1, got {self.max_attempts}")


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


# --------------------------------------------------------------------------- target shapes


def target_eligible_cells(gmap: GridMap, sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE,
                          line_of_sight: str = DEFAULT_LINE_OF_SIGHT) -> np.ndarray:
    """``(H, W)`` bool of the cells that may hold a target: seeable from a reachable cell, not obstacle.

    Cached on the map, because :func:`sample_targets` needs it at every episode reset.
    """
    return _eligible_and_index(gmap, sensor_half_size, line_of_sight)[0]


def _eligible_and_index(gmap: GridMap, sensor_half_size: int,
                        line_of_sight: str = DEFAULT_LINE_OF_SIGHT) -> tuple[np.ndarray, np.ndarray]:
    def build() -> tuple[np.ndarray, np.ndarray]:
        eligible = seeable_cells(gmap, sensor_half_size, line_of_sight) & ~gmap.obstacle
        eligible.setflags(write=False)
        flat = np.flatnonzero(eligible)
        flat.setflags(write=False)
        return eligible, flat

    return gmap.memo(("target_eligible", sensor_half_size, line_of_sight), build)


def _shape_mask(rng: np.random.Generator, area: float, shape: tuple[int, int],
                centre: tuple[int, int]) -> tuple[slice, slice, np.ndarray]:
    """A rectangle or an elliptic blob of about ``area`` cells around ``centre``, clipped to the map.

    Returned as the bounding-box slices and the bool mask inside them, so callers touch only the box.
    """
    h, w = shape
    aspect = math.exp(rng.uniform(-0.7, 0.7))  # rows/cols ratio between 1:2 and 2:1
    blob = rng.random() < 0.5
    if blob:
        # Ellipse area is pi * a * b; the semi-axes give the box half-sides.
        a = math.sqrt(area * aspect / math.pi)
        b = area / (math.pi * max(a, 1e-9))
        half_r, half_c = max(int(math.ceil(a)), 0), max(int(math.ceil(b)), 0)
    else:
        rows = max(1, int(round(math.sqrt(area * aspect))))
        cols = max(1, int(round(area / rows)))
        half_r, half_c = rows // 2, cols // 2
    r, c = centre
    r0, r1 = max(0, r - half_r), min(h, r + half_r + 1)
    c0, c1 = max(0, c - half_c), min(w, c + half_c + 1)
    if not blob:
        return slice(r0, r1), slice(c0, c1), np.ones((r1 - r0, c1 - c0), dtype=bool)
    dr = (np.arange(r0, r1) - r)[:, None] / max(a, 0.5)
    dc = (np.arange(c0, c1) - c)[None, :] / max(b, 0.5)
    inside = dr * dr + dc * dc <= 1.0
    inside[r - r0, c - c0] = True  # the centre always belongs to its blob, however thin
    return slice(r0, r1), slice(c0, c1), inside


def _keep_nearest(new: np.ndarray, keep: int, centre_in_box: tuple[int, int]) -> np.ndarray:
    """Trim ``new`` to its ``keep`` cells nearest the shape centre, so a cut shape stays compact."""
    rows, cols = np.nonzero(new)
    dist = (rows - centre_in_box[0]) ** 2 + (cols - centre_in_box[1]) ** 2
    order = np.argsort(dist, kind="stable")[:keep]
    trimmed = np.zeros_like(new)
    trimmed[rows[order], cols[order]] = True
    return trimmed


def _paint_shapes(eligible: np.ndarray, flat: np.ndarray, rng: np.random.Generator,
                  count_range: tuple[int, int], shape_count: tuple[int, int]) -> np.ndarray:
    """Paint random shapes on ``eligible`` until their cell count lies in ``count_range``.

    The goal is drawn uniformly in the range; shapes are centred on eligible cells so few are wasted
    on obstacles, and the last shape is trimmed if it would overshoot the upper bound.
    """
    h, w = eligible.shape
    mask = np.zeros((h, w), dtype=bool)
    if flat.size == 0:
        return mask
    lo, hi = count_range
    goal = int(rng.integers(lo, hi + 1))
    n_shapes = int(rng.integers(shape_count[0], shape_count[1] + 1))
    # Shapes also cover obstacles and unseeable cells; inflating the area by the eligible share keeps
    # the number of shapes near n_shapes on cluttered maps.
    density = flat.size / eligible.size
    count = 0
    for i in range(4 * n_shapes + 8):
        if count >= goal:
            break
        remaining = goal - count
        area = max(1.0, remaining / max(n_shapes - i, 1) / max(density, 0.05))
        centre_flat = int(flat[rng.integers(flat.size)])
        centre = cell_of(centre_flat, w)
        rs, cs, inside = _shape_mask(rng, area, (h, w), centre)
        new = inside & eligible[rs, cs] & ~mask[rs, cs]
        added = int(new.sum())
        if count + added > hi:
            new = _keep_nearest(new, hi - count, (centre[0] - rs.start, centre[1] - cs.start))
            added = hi - count
        mask[rs, cs] |= new
        count += added
    if count == 0:
        mask.flat[int(flat[rng.integers(flat.size)])] = True
    return mask


def _count_range(total: int, fraction_range: tuple[float, float]) -> tuple[int, int]:
    """Inclusive target-cell count bounds for ``fraction_range`` of ``total`` cells, at least one."""
    lo_f, hi_f = fraction_range
    lo = max(1, math.ceil(lo_f * total - 1e-9))
    hi = max(lo, math.floor(hi_f * total + 1e-9))
    return min(lo, total), min(hi, total)


def sample_targets(gmap: GridMap, rng: np.random.Generator,
                   fraction_range: tuple[float, float] = (0.2, 0.5),
                   sensor_half_size: int = DEFAULT_SENSOR_HALF_SIZE, *,
                   line_of_sight: str = DEFAULT_LINE_OF_SIGHT) -> np.ndarray:
    """A fresh ``(H, W)`` bool target layer of random rectangles and blobs (uavSim style).

    The targets cover a fraction, drawn uniformly from ``fraction_range``, of the eligible cells:
    those not obstacles and seeable from a cell reachable from a landing zone (see
    :func:`target_eligible_cells`), so every target can be covered. Never empty; deterministic given
    ``rng``. The map's own target layer is ignored.
    """
    lo, hi = fraction_range
    if not 0.0 < lo <= hi <= 1.0:
        raise ValueError(f"fraction_range must satisfy 0 < low <= high <= 1, got {fraction_range}")
    eligible, flat = _eligible_and_index(gmap, sensor_half_size, line_of_sight)
    if flat.size == 0:
        raise MapError(gmap.source, "no cell can hold a target: nothing is seeable from a landing zone")
    return _paint_shapes(eligible, flat, rng, _count_range(flat.size, fraction_range), DEFAULT_TARGET_SHAPES)


# --------------------------------------------------------------------------- city layout


def _block_spans(length: int, rng: np.random.Generator, cfg: CityGeneratorConfig) -> list[tuple[int, int]]:
    """Inclusive ``(start, end)`` block spans along one axis; the gaps between them are streets."""
    bmin, bmax = cfg.block_size
    smin, smax = cfg.street_width
    spans = []
    # Half the maps start with a border street, half with blocks touching the edge.
    pos = int(rng.integers(smin, smax + 1)) if rng.random() < 0.5 else 0
    while pos < length:
        end = min(pos + int(rng.integers(bmin, bmax + 1)), length) - 1
        # A sliver of block at the far edge would be a wall, not a block: leave it as street.
        if end - pos + 1 >= max(2, bmin // 2):
            spans.append((pos, end))
        pos = end + 1 + int(rng.integers(smin, smax + 1))
    return spans


def _lot_spans(start: int, end: int, rng: np.random.Generator, cfg: CityGeneratorConfig) -> list[tuple[int, int]]:
    lmin, lmax = cfg.lot_size
    spans = []
    pos = start
    while pos <= end:
        stop = min(pos + int(rng.integers(lmin, lmax + 1)) - 1, end)
        spans.append((pos, stop))
        pos = stop + 1 + (1 if rng.random() < cfg.passage_probability else 0)
    return spans


def _build_blocks(shape: tuple[int, int], rng: np.random.Generator,
                  cfg: CityGeneratorConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Obstacle layer, building heights (m) and the block mask (everything that is not street)."""
    h, w = shape
    obstacle = np.zeros(shape, dtype=bool)
    heights = np.zeros(shape, dtype=np.float32)
    in_block = np.zeros(shape, dtype=bool)
    for r0, r1 in _block_spans(h, rng, cfg):
        for c0, c1 in _block_spans(w, rng, cfg):
            in_block[r0:r1 + 1, c0:c1 + 1] = True
            if rng.random() < cfg.open_block_probability:
                continue
            for a, b in _lot_spans(r0, r1, rng, cfg):
                for d, e in _lot_spans(c0, c1, rng, cfg):
                    if rng.random() < cfg.building_density:
                        digit = int(rng.integers(cfg.height_range[0], cfg.height_range[1] + 1))
                        obstacle[a:b + 1, d:e + 1] = True
                        heights[a:b + 1, d:e + 1] = digit * DEFAULT_HEIGHT_STEP
    return obstacle, heights, in_block


def _window_all(mask: np.ndarray, size: int) -> np.ndarray:
    """``(H-size+1, W-size+1)`` bool: is the ``size`` x ``size`` window with this top-left all True?"""
    h, w = mask.shape
    if size > h or size > w:
        return np.zeros((0, 0), dtype=bool)
    csum = np.zeros((h + 1, w + 1), dtype=np.int32)
    csum[1:, 1:] = mask.astype(np.int32).cumsum(0).cumsum(1)
    total = csum[size:, size:] - csum[:-size, size:] - csum[size:, :-size] + csum[:-size, :-size]
    return total == size * size


def _pad_candidates(free: np.ndarray, street: np.ndarray, size: int) -> tuple[np.ndarray, int]:
    """Top-left corners where a pad fits, preferring streets, then any free cells, then smaller pads."""
    for pad in range(size, 0, -1):
        for allowed in (free & street, free):
            corners = np.argwhere(_window_all(allowed, pad))
            if len(corners):
                return corners, pad
    return np.zeros((0, 2), dtype=np.int64), 0


def _place_landing(free: np.ndarray, street: np.ndarray, rng: np.random.Generator,
                   cfg: CityGeneratorConfig) -> np.ndarray:
    """Landing layer: pads spread out by picking, after a random first one, far-away corners."""
    h, w = free.shape
    landing = np.zeros((h, w), dtype=bool)
    count = cfg.landing_pad_count or max(1, math.ceil(h * w / CELLS_PER_PAD))
    corners, pad = _pad_candidates(free, street, cfg.landing_pad_size)
    if pad == 0:
        return landing
    # Chebyshev gap from each corner to its nearest placed pad, kept up to date one pad at a time: recomputing
    # it against every pad so far made big maps (256 pads on 512x512) cost O(pads^2 * corners).
    gap: np.ndarray | None = None
    for _ in range(count):
        if gap is None:
            choices = np.arange(len(corners))
        else:
            # A gap of pad + 1 keeps a free ring between pads.
            ok = gap >= pad + 1
            if not ok.any():
                break
            far = gap >= np.quantile(gap[ok], 0.8)
            choices = np.flatnonzero(ok & far)
        r, c = corners[int(choices[rng.integers(len(choices))])]
        landing[r:r + pad, c:c + pad] = True
        gap = _nearer_gap(gap, corners, r, c)
    return landing


def _nearer_gap(gap: np.ndarray | None, corners: np.ndarray, r: int, c: int) -> np.ndarray:
    """``gap`` lowered to each corner's Chebyshev distance to the corner ``(r, c)`` where it is nearer."""
    to_new = np.maximum(np.abs(corners[:, 0] - r), np.abs(corners[:, 1] - c))
    return to_new if gap is None else np.minimum(gap, to_new, out=gap)


def _place_nfz(shape: tuple[int, int], landing: np.ndarray, rng: np.random.Generator,
               cfg: CityGeneratorConfig) -> np.ndarray:
    """No-fly rectangles kept ``PAD_MARGIN`` cells clear of every landing pad."""
    h, w = shape
    protected = np.zeros(shape, dtype=bool)
    for r, c in np.argwhere(landing):
        protected[max(0, r - PAD_MARGIN):r + PAD_MARGIN + 1, max(0, c - PAD_MARGIN):c + PAD_MARGIN + 1] = True
    nfz = np.zeros(shape, dtype=bool)
    for _ in range(int(rng.integers(cfg.nfz_count[0], cfg.nfz_count[1] + 1))):
        for _try in range(10):
            rows = min(h, int(rng.integers(cfg.nfz_size[0], cfg.nfz_size[1] + 1)))
            cols = min(w, int(rng.integers(cfg.nfz_size[0], cfg.nfz_size[1] + 1)))
            r0, c0 = int(rng.integers(0, h - rows + 1)), int(rng.integers(0, w - cols + 1))
            if not protected[r0:r0 + rows, c0:c0 + cols].any():
                nfz[r0:r0 + rows, c0:c0 + cols] = True
                break
    return nfz


def _layout_quality(gmap: GridMap, count_range: tuple[int, int]) -> int:
    """0, 1 or 2 soft goals met: enough of the city reachable, target count in range."""
    open_cells = int((~gmap.blocked).sum())
    reachable_ok = int(reachable_cells(gmap).sum()) >= MIN_REACHABLE_SHARE * open_cells
    n_targets = int(gmap.target.sum())
    return int(reachable_ok) + int(count_range[0] <= n_targets <= count_range[1])


def _draw_city(height: int, width: int, rng: np.random.Generator, cfg: CityGeneratorConfig,
               name: str, source: str) -> tuple[GridMap, int]:
    """One candidate map and its quality score; valid by construction."""
    obstacle, heights, in_block = _build_blocks((height, width), rng, cfg)
    if obstacle.all():
        obstacle[0, 0] = False  # a landing cell must exist somewhere; only degenerate configs get here
        heights[0, 0] = 0.0
    landing = _place_landing(~obstacle, ~in_block, rng, cfg)
    nfz = _place_nfz((height, width), landing, rng, cfg)
    # Buildings inside an NFZ become 'X' cells, which the text format gives the default height.
    heights = np.where(obstacle & nfz, np.float32(DEFAULT_BUILDING_HEIGHT), heights).astype(np.float32)
    empty = np.zeros((height, width), dtype=bool)
    layout = GridMap(name=name, obstacle=obstacle, nfz=nfz, landing=landing, target=empty,
                     heights=heights, cell_size=cfg.cell_size, source=source)
    eligible, flat = _eligible_and_index(layout, cfg.sensor_half_size)
    free_range = _count_range(int((~obstacle).sum()), cfg.target_fraction)
    # Targets can only go on eligible cells, so clip the goal to what is there.
    paint_range = (min(free_range[0], flat.size), min(free_range[1], flat.size))
    target = _paint_shapes(eligible, flat, rng, paint_range, cfg.target_shape_count)
    gmap = layout.with_targets(target)  # keeps the layout's visibility and reachability
    return gmap, _layout_quality(gmap, free_range)


def generate_city_map(height: int, width: int, seed: int, *,
                      config: CityGeneratorConfig | None = None) -> GridMap:
    """A city-like map of ``height`` x ``width`` cells, the same for the same seed and config.

    Layouts that leave most of the city unreachable or miss the target fraction are redrawn with a
    seed derived from ``(seed, attempt)``; after ``config.max_attempts`` the best layout is returned.
    The result always passes :func:`validate_map` with ``config.sensor_half_size``.
    """
    cfg = config or CityGeneratorConfig()
    if height < MIN_SIDE or width < MIN_SIDE:
        raise ValueError(f"generated maps need at least {MIN_SIDE}x{MIN_SIDE} cells, got {height}x{width}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    name = f"generated-{height}x{width}-seed{seed}"
    source = f"generated:{height}x{width}:seed={seed}"
    best: tuple[GridMap, int] | None = None
    for attempt in range(cfg.max_attempts):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), attempt]))
        candidate = _draw_city(height, width, rng, cfg, name, source)
        if best is None or candidate[1] > best[1]:
            best = candidate
        if best[1] == 2:
            break
    gmap = best[0]
    validate_map(gmap, sensor_half_size=cfg.sensor_half_size)  # guaranteed by construction; checked anyway
    return gmap


# --------------------------------------------------------------------------- spec strings

_SPEC_SIZE = re.compile(r"^(\d+)x(\d+)$")


def _parse_spec_value(spec: str, key: str, raw: str, default: object) -> object:
    """Parse ``raw`` like the config field's default: int, float, or an ``a-b`` range of either."""
    try:
        if isinstance(default, tuple):
            parts = raw.split("-")
            if len(parts) != 2:
                raise ValueError
            kind = type(default[0])
            return kind(parts[0]), kind(parts[1])
        if isinstance(default, bool):
            raise ValueError
        if default is None or isinstance(default, int):
            return int(raw)
        return float(raw)
    except ValueError:
        example = "low-high" if isinstance(default, tuple) else type(default or 0).__name__
        raise MapError(spec, f"bad value '{raw}' for '{key}' (expected {example})") from None


def generate_map_from_spec(spec: str) -> GridMap:
    """Build a map from ``"generated:HxW[:key=value...]"``, e.g. ``"generated:32x32:seed=3"``.

    ``seed`` defaults to 0. Any :class:`CityGeneratorConfig` field may follow, ranges written
    ``low-high``: ``"generated:48x64:seed=7:nfz_count=2-4:building_density=0.6"``.
    """
    parts = spec.strip().split(":")
    if len(parts) < 2 or parts[0].lower() != "generated":
        raise MapError(spec, "a generated-map spec looks like 'generated:32x32:seed=3'")
    size = _SPEC_SIZE.match(parts[1].strip().lower())
    if not size:
        raise MapError(spec, f"bad size '{parts[1]}' (expected HEIGHTxWIDTH, e.g. 32x32)")
    height, width = int(size.group(1)), int(size.group(2))
    defaults = {f.name: getattr(CityGeneratorConfig(), f.name) for f in fields(CityGeneratorConfig)}
    seed, overrides = 0, {}
    for item in parts[2:]:
        key, sep, raw = (s.strip() for s in item.partition("="))
        if not sep or not raw:
            raise MapError(spec, f"bad option '{item}' (expected key=value)")
        if key == "seed":
            if not raw.isdigit():
                raise MapError(spec, f"seed must be a non-negative integer, got '{raw}'")
            seed = int(raw)
        elif key in defaults:
            overrides[key] = _parse_spec_value(spec, key, raw, defaults[key])
        else:
            raise MapError(spec, f"unknown option '{key}' (expected seed or one of {', '.join(defaults)})")
    try:
        config = replace(CityGeneratorConfig(), **overrides)
        return generate_city_map(height, width, seed, config=config)
    except MapError:
        raise
    except ValueError as exc:
        raise MapError(spec, str(exc)) from None
