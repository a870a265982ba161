"""How big a task may be: sensor and crop sizes bounded by the map, and the memory a batched core needs.

Every table the grid core keeps grows with the number of cells (times the footprint or the action count),
and the per-env state with cells times envs; nothing grows with the square of the map. Before allocating,
:func:`check_core_fits` adds them up and refuses a task that would not fit, saying what does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.observation import STATIC_TABLE_BYTES, static_local_table_bytes
from hrgl_bench.maps.gridmap import MapError

MEMORY_ENV = "HRGL_BENCH_MEMORY_GB"
GIB = 2**30
_DEFAULTS = TaskConfig()


def memory_limit_bytes() -> int:
    """``$HRGL_BENCH_MEMORY_GB`` if set, else half of this machine's physical memory."""
    raw = os.environ.get(MEMORY_ENV)
    if raw:
        try:
            value = float(raw)
        except ValueError:
            raise ValueError(f"{MEMORY_ENV} must be a number of GiB, got {raw!r}") from None
        if not value > 0:
            raise ValueError(f"{MEMORY_ENV} must be positive, got {raw!r}")
        return int(value * GIB)
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (ValueError, OSError, AttributeError):
        return 8 * GIB


def size_bounds(shape: tuple[int, int]) -> tuple[int, int]:
    """Largest useful (sensor_half_size, local_size) on a map: beyond them a footprint covers the whole map
    from anywhere, and a crop holds it whole wherever it is centred. The defaults are always allowed."""
    side = max(shape)
    return max(side - 1, _DEFAULTS.sensor_half_size), max(2 * side - 1, _DEFAULTS.local_size)


def check_sizes_fit_map(config: TaskConfig, shape: tuple[int, int], source: str) -> None:
    """Refuse a footprint or crop larger than the map can use (they cost time and memory for nothing)."""
    max_half, max_local = size_bounds(shape)
    if config.sensor_half_size > max_half:
        raise MapError(source, f"sensor_half_size {config.sensor_half_size} is larger than a {shape[0]}x{shape[1]} "
                       f"map can use: at most {max_half} (the footprint then covers the whole map from anywhere)")
    if config.local_size > max_local:
        raise MapError(source, f"local_size {config.local_size} is larger than a {shape[0]}x{shape[1]} map can use: "
                       f"at most {max_local} (a crop centred anywhere then holds the whole map)")
    if config.global_pool > max(shape):
        raise MapError(source, f"global_pool {config.global_pool} is larger than a {shape[0]}x{shape[1]} map can "
                       f"use: at most {max(shape)} (one block then pools the whole map)")


@dataclass(frozen=True)
class CoreFootprint:
    """Estimated bytes of a batched core, by part."""

    parts: dict[str, int]

    @property
    def total(self) -> int:
        return sum(self.parts.values())

    def describe(self) -> str:
        return ", ".join(f"{name} {size / GIB:.2f}" for name, size in self.parts.items() if size >= GIB / 100)


def estimate_core_bytes(shape: tuple[int, int], config: TaskConfig, num_envs: int) -> CoreFootprint:
    """What :class:`~hrgl_bench.envs.grid.core.GridCore` allocates for this map, task and env count."""
    h, w = shape
    cells = h * w
    footprint = (2 * config.sensor_half_size + 1) ** 2
    pad = max(config.local_size // 2, config.sensor_half_size, 1)
    padded = (h + 2 * pad) * (w + 2 * pad)
    blocks = -(-h // config.global_pool) * -(-w // config.global_pool)
    actions = config.num_actions
    static_table = static_local_table_bytes(h, w, config.local_size)
    parts = {
        # The visibility table (bool) and the sensor's padded indices (int64) per cell and footprint offset,
        # plus the int64 temporaries of building them.
        "sensor": cells * footprint * (1 + 8 + 8),
        "moves": cells * actions * (8 + 1 + 1 + 8) + cells * 8,  # + the action masks' distances home
        "map": cells * 40 + padded * 8,
        "static crops": static_table if static_table <= STATIC_TABLE_BYTES else 0,
        "coverage": num_envs * (padded * 2 + (blocks + 1) * 4 + (cells if config.random_targets else 0)),
        "observations": num_envs * (4 * config.local_size ** 2 + 5 * blocks * 4 + 12),
    }
    if config.line_of_sight == "uavsim":
        parts["sensor"] += (2 * h - 1) * (2 * w - 1) * (2 * config.sensor_half_size * 4 * 2 + 8)
    return CoreFootprint(parts)


def check_core_fits(shape: tuple[int, int], config: TaskConfig, num_envs: int, source: str) -> None:
    """Raise :class:`MapError` when the core would need more than :func:`memory_limit_bytes`."""
    check_sizes_fit_map(config, shape, source)
    limit = memory_limit_bytes()
    need = estimate_core_bytes(shape, config, num_envs)
    if need.total <= limit:
        return
    per_env = estimate_core_bytes(shape, config, 2).total - estimate_core_bytes(shape, config, 1).total
    fixed = need.total - num_envs * per_env
    envs_fit = max(0, (limit - fixed) // per_env) if per_env else 0
    side = _largest_square_side(config, num_envs, limit)
    fits = (f"at most {envs_fit} env(s) fit on this map" if envs_fit else "not even one env fits on this map")
    raise MapError(source, f"a {shape[0]}x{shape[1]} map with {num_envs} env(s), sensor_half_size "
                   f"{config.sensor_half_size} and local_size {config.local_size} needs about "
                   f"{need.total / GIB:.1f} GiB (GiB by part: {need.describe()}), over the limit of "
                   f"{limit / GIB:.1f} GiB (${MEMORY_ENV}, default half the machine's memory); {fits}, and "
                   f"with {num_envs} env(s) a map of up to about {side}x{side} cells")


def _largest_square_side(config: TaskConfig, num_envs: int, limit: int) -> int:
    lo, hi = 1, 1 << 16
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if estimate_core_bytes((mid, mid), config, num_envs).total <= limit:
            lo = mid
        else:
            hi = mid - 1
    return lo
