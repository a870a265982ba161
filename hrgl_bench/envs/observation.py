"""The multi-scale observation (paper section 2.2.2), shared by the grid and MuJoCo variants.

Layout, for N environments (single envs drop the leading N):

==============  =========  ====================  ==================================================
key             dtype      shape                 content
==============  =========  ====================  ==================================================
``local``       uint8      (N, 4, l, l)          egocentric crop centred on the UAV, channels
                                                 [obstacle, nfz, landing, uncovered target], 0/1;
                                                 outside the map obstacle = nfz = 1, others 0
``global``      float32    (N, 5, ceil(H/g),     the map average-pooled in g-by-g blocks, channels
                           ceil(W/g))            [obstacle, nfz, landing, uncovered target, uav];
                                                 partial border blocks pool the same padding as
                                                 ``local``; ``uav`` is 1 in the UAV's block
``battery``     float32    (N, 1)                remaining battery / the battery range's maximum
``position``    float32    (N, 2)                (row, col) / (H - 1, W - 1), in [0, 1]
==============  =========  ====================  ==================================================

Static channels depend only on the position, so on maps up to :data:`STATIC_TABLE_BYTES` their local crops
come from a per-position table (larger maps gather them from a strided view of the padded layers, with the
same values), and their pooled maps are written once into the output buffer; only the target and ``uav``
channels change per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.coverage import CoverageTracker, PaddedLayout
from hrgl_bench.maps.gridmap import GridMap

LOCAL_CHANNELS = ("obstacle", "nfz", "landing", "target")
GLOBAL_CHANNELS = ("obstacle", "nfz", "landing", "target", "uav")
OBS_KEYS = ("local", "global", "battery", "position")
# Up to this size the static local crops are a per-position table (a gather of contiguous rows is the
# fastest copy); beyond it they are cut from the padded layers at every build.
STATIC_TABLE_BYTES = 64 * 2**20
# Up to this size the first observations from every start cell are a table (:class:`StartViews`).
START_TABLE_BYTES = 16 * 2**20


def static_local_table_bytes(height: int, width: int, local_size: int) -> int:
    """Bytes of the per-position table of static local crops (3 uint8 channels of l x l per cell)."""
    return height * width * 3 * local_size * local_size


@dataclass(frozen=True)
class ObservationShape:
    local: tuple[int, int, int]
    global_: tuple[int, int, int]

    def space(self) -> gym.spaces.Dict:
        return gym.spaces.Dict({
            "local": gym.spaces.Box(0, 1, self.local, dtype=np.uint8),
            "global": gym.spaces.Box(0.0, 1.0, self.global_, dtype=np.float32),
            "battery": gym.spaces.Box(0.0, 1.0, (1,), dtype=np.float32),
            "position": gym.spaces.Box(0.0, 1.0, (2,), dtype=np.float32),
        })


def layout_for(gmap: GridMap, config: TaskConfig) -> PaddedLayout:
    pad = max(config.local_size // 2, config.sensor_half_size, 1)
    return PaddedLayout(gmap.shape[0], gmap.shape[1], pad)


def _pool_static(layer: np.ndarray, pool: int, pad_value: float) -> np.ndarray:
    h, w = layer.shape
    gh, gw = -(-h // pool), -(-w // pool)
    full = np.full((gh * pool, gw * pool), pad_value, dtype=np.float32)
    full[:h, :w] = layer
    return full.reshape(gh, pool, gw, pool).mean(axis=(1, 3), dtype=np.float32)


class ObservationBuilder:
    """Builds batched observations from positions, the coverage tracker and the battery."""

    def __init__(self, gmap: GridMap, config: TaskConfig, layout: PaddedLayout):
        self.layout = layout
        self.local_size = l = config.local_size
        self.pool = config.global_pool
        self.battery_scale = np.float32(1.0 / config.battery_range[1])
        h, w = gmap.shape
        rows, cols = gmap.cell_of(np.arange(h * w))
        # Top-left corner of each position's crop in padded coordinates.
        self._crop_row = rows + layout.pad - l // 2
        self._crop_col = cols + layout.pad - l // 2
        statics = np.stack([layout.pad_layer(gmap.obstacle, 1), layout.pad_layer(gmap.nfz, 1),
                            layout.pad_layer(gmap.landing, 0)]).astype(np.uint8)
        # (cells, 3, l, l) crops of a strided view: gathered per build, or once into a table on small maps.
        self._static_windows = sliding_window_view(statics, (l, l), axis=(1, 2)).transpose(1, 2, 0, 3, 4)
        self._static_local = None
        if static_local_table_bytes(h, w, l) <= STATIC_TABLE_BYTES:
            self._static_local = np.ascontiguousarray(self._static_windows[self._crop_row, self._crop_col])
        self._env_indices = np.arange(0)
        self._static_global = np.stack([
            _pool_static(gmap.obstacle, self.pool, 1.0), _pool_static(gmap.nfz, self.pool, 1.0),
            _pool_static(gmap.landing, self.pool, 0.0)])
        gh, gw = self._static_global.shape[1:]
        self._uav_row, self._uav_col = rows // self.pool, cols // self.pool
        self._position = np.stack([rows / max(h - 1, 1), cols / max(w - 1, 1)], axis=1).astype(np.float32)
        self.shape = ObservationShape(local=(4, l, l), global_=(5, gh, gw))
        self._inv_block_area = np.float32(1.0 / (self.pool * self.pool))
        # One env's global map with its static channels set: the template each build_one copies.
        self._global_one = np.zeros(self.shape.global_, dtype=np.float32)
        self._global_one[:3] = self._static_global
        # Python lists for build_one: indexing them is cheaper than reading numpy scalars.
        self._crop_one = list(zip(self._crop_row.tolist(), self._crop_col.tolist(), strict=True))
        self._uav_one = list(zip(self._uav_row.tolist(), self._uav_col.tolist(), strict=True))
        self._battery_scale_one = float(self.battery_scale)

    def _env_index(self, n: int) -> np.ndarray:
        if len(self._env_indices) != n:
            self._env_indices = np.arange(n)
        return self._env_indices

    def allocate(self, num_envs: int) -> dict[str, np.ndarray]:
        """Buffers for :meth:`build`: only the static pooled channels are set, since build writes the rest."""
        buffers = {
            "local": np.empty((num_envs, *self.shape.local), dtype=np.uint8),
            "global": np.empty((num_envs, *self.shape.global_), dtype=np.float32),
            "battery": np.empty((num_envs, 1), dtype=np.float32),
            "position": np.empty((num_envs, 2), dtype=np.float32),
        }
        self.refill_static(buffers)
        return buffers

    def refill_static(self, buffers: dict[str, np.ndarray]) -> None:
        """Write the static pooled channels, the only part of the buffers :meth:`build` does not write."""
        buffers["global"][:, :3] = self._static_global

    def build(self, out: dict[str, np.ndarray], pos: np.ndarray, coverage: CoverageTracker,
              battery: np.ndarray) -> dict[str, np.ndarray]:
        """Fill ``out`` (from :meth:`allocate`) for all envs; ``pos`` are flat map cells (N,)."""
        n = len(pos)
        local = out["local"]
        if self._static_local is not None:
            local[:, :3] = self._static_local[pos]
        else:
            local[:, :3] = self._static_windows[self._crop_row[pos], self._crop_col[pos]]
        local[:, 3] = coverage.windows(self.local_size)[self._env_index(n), self._crop_row[pos], self._crop_col[pos]]
        glob = out["global"]
        gh, gw = self.shape.global_[1:]
        # Written in place: at N = 1024 the temporaries cost as much as the arithmetic.
        np.multiply(coverage.block_uncovered[:, :-1].reshape(n, gh, gw), self._inv_block_area, out=glob[:, 3],
                    casting="unsafe")
        # Cleared and set per build: a per-cell one-hot table would grow with the square of the map.
        uav = glob[:, 4]
        uav.fill(0.0)
        uav[self._env_index(n), self._uav_row[pos], self._uav_col[pos]] = 1.0
        np.multiply(battery, self.battery_scale, out=out["battery"][:, 0], casting="unsafe")
        np.take(self._position, pos, axis=0, out=out["position"])
        return out

    def build_rows(self, out: dict[str, np.ndarray], envs: np.ndarray, pos: np.ndarray, coverage: CoverageTracker,
                   battery: np.ndarray) -> None:
        """Rebuild only the rows ``envs`` (int64 env indices) of ``out``, with :meth:`build`'s values: after a
        same-step reset only the restarted envs' observations change, and rebuilding every row would double the
        step's observation cost. ``pos`` and ``battery`` are the whole batch's (N,) arrays."""
        cells = pos[envs]
        rows, cols = self._crop_row[cells], self._crop_col[cells]
        local = out["local"]
        static = self._static_local
        local[envs, :3] = static[cells] if static is not None else self._static_windows[rows, cols]
        local[envs, 3] = coverage.windows(self.local_size)[envs, rows, cols]
        gh, gw = self.shape.global_[1:]
        glob = out["global"]
        # build's unsafe-cast multiplies compute in float64 (an int32 array times a float32 scalar) and round once
        # to float32, as these assignments do: the same values.
        glob[envs, 3] = coverage.block_uncovered[envs, :-1].reshape(-1, gh, gw) * self._inv_block_area
        glob[envs, 4] = 0.0
        glob[envs, 4, self._uav_row[cells], self._uav_col[cells]] = 1.0
        out["battery"][envs, 0] = battery[envs] * self.battery_scale
        out["position"][envs] = self._position[cells]

    def build_one(self, pos: int, coverage: CoverageTracker, env: int, battery: float) -> dict[str, np.ndarray]:
        """One env's observation as fresh arrays, with Python-scalar indexing: the values of :meth:`build`'s row
        ``env`` (the same operations per element), without its per-call batch overhead (the single env's path).
        ``pos`` is the flat map cell, ``battery`` the env's battery as a Python number."""
        gh, gw = self.shape.global_[1:]
        local = np.empty(self.shape.local, dtype=np.uint8)
        row, col = self._crop_one[pos]
        local[:3] = self._static_local[pos] if self._static_local is not None else self._static_windows[row, col]
        local[3] = coverage.windows(self.local_size)[env, row, col]
        glob = self._global_one.copy()
        np.multiply(coverage.block_uncovered[env, :-1].reshape(gh, gw), self._inv_block_area, out=glob[3],
                    casting="unsafe")
        uav_row, uav_col = self._uav_one[pos]
        glob[4, uav_row, uav_col] = 1.0
        # float64 product rounded to float32, as build's unsafe-cast multiply does.
        battery_obs = np.array([battery * self._battery_scale_one], dtype=np.float32)
        return {"local": local, "global": glob, "battery": battery_obs, "position": self._position[pos].copy()}


class StartViews:
    """The first observation of an episode from each of its possible start cells, for a task whose targets are the
    map's own: then it depends only on the start cell and the battery, so restarting envs in a same-step autoreset
    is three gathers and a multiply instead of a rebuild of their rows. The table is built once by
    :meth:`ObservationBuilder.build` itself (one fresh episode per start cell), so its values are build's."""

    def __init__(self, builder: ObservationBuilder, coverage: CoverageTracker, cells: np.ndarray, targets: np.ndarray):
        fresh = CoverageTracker(coverage.layout, len(cells), builder.pool, tuple(coverage.milestones.tolist()))
        fresh.reset(np.arange(len(cells)), targets)
        table = builder.build(builder.allocate(len(cells)), cells, fresh, np.zeros(len(cells), dtype=np.int32))
        self.local, self.global_, self.position = table["local"], table["global"], table["position"]
        self.battery_scale = builder.battery_scale
        # Flat map cell -> row of the table (-1: not a start cell).
        self.row_of = np.full(coverage.layout.height * coverage.layout.width, -1, dtype=np.int64)
        self.row_of[cells] = np.arange(len(cells))

    @staticmethod
    def table_bytes(builder: ObservationBuilder, num_cells: int) -> int:
        local = int(np.prod(builder.shape.local))
        return num_cells * (local + 4 * int(np.prod(builder.shape.global_)) + 8)

    def write(self, out: dict[str, np.ndarray], envs: np.ndarray, pos: np.ndarray, battery: np.ndarray) -> None:
        """Set rows ``envs`` of ``out`` to the first observations of episodes just begun at ``pos[envs]``."""
        # take(): a third of fancy indexing's cost for these few rows.
        rows = self.row_of.take(pos.take(envs))
        out["local"][envs] = self.local.take(rows, axis=0)
        out["global"][envs] = self.global_.take(rows, axis=0)
        out["position"][envs] = self.position.take(rows, axis=0)
        # build's unsafe-cast multiply: float64 (int32 times a float32 scalar), rounded once to float32, as here.
        out["battery"][envs, 0] = battery.take(envs) * self.battery_scale
