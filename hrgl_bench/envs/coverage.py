"""Coverage bookkeeping over N environments, shared by the grid core and the MuJoCo variant.

Uncovered targets are stored per environment on a padded copy of the map, so that sensor footprints
and local crops near the border index into padding instead of needing bounds checks. Padding cells are
never targets. A running count of uncovered targets per g-by-g block feeds the pooled global map
without re-pooling every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from hrgl_bench.maps.gridmap import cell_of


@dataclass(frozen=True)
class PaddedLayout:
    """Index arithmetic between the map's flat cells and a padded flat grid."""

    height: int
    width: int
    pad: int

    def __post_init__(self) -> None:
        if self.pad < 1:
            raise ValueError(f"pad must be >= 1 so a padding cell exists, got {self.pad}")

    @property
    def padded_height(self) -> int:
        return self.height + 2 * self.pad

    @property
    def padded_width(self) -> int:
        return self.width + 2 * self.pad

    @property
    def padded_cells(self) -> int:
        return self.padded_height * self.padded_width

    @property
    def padding_cell(self) -> int:
        """A padded index that lies outside the map: the always-empty sink for invalid lookups."""
        return 0

    def to_padded(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        return (np.asarray(rows) + self.pad) * self.padded_width + np.asarray(cols) + self.pad

    def flat_to_padded(self, flat: np.ndarray) -> np.ndarray:
        rows, cols = cell_of(np.asarray(flat), self.width)
        return self.to_padded(rows, cols)

    def pad_layer(self, layer: np.ndarray, value) -> np.ndarray:
        return np.pad(layer, self.pad, constant_values=value)


def pooled_block_ids(layout: PaddedLayout, pool: int) -> tuple[np.ndarray, int, int]:
    """Block id of every padded cell (padding cells map to the extra id ``gh * gw``)."""
    h, w = layout.height, layout.width
    gh, gw = -(-h // pool), -(-w // pool)
    rows, cols = cell_of(np.arange(h * w), w)
    ids = np.full(layout.padded_cells, gh * gw, dtype=np.int64)
    ids[layout.to_padded(rows, cols)] = (rows // pool) * gw + cols // pool
    return ids, gh, gw


class CoverageTracker:
    """Which targets each of N environments has covered, and the metrics derived from it."""

    def __init__(self, layout: PaddedLayout, num_envs: int, pool: int, milestones: tuple[float, ...]):
        self.layout = layout
        self.num_envs = num_envs
        self.block_ids, self.global_h, self.global_w = pooled_block_ids(layout, pool)
        self.num_blocks = self.global_h * self.global_w
        self.milestones = np.asarray(milestones, dtype=np.float64)
        self._milestone_list = [float(m) for m in milestones]
        self.uncovered = np.zeros((num_envs, layout.padded_cells), dtype=bool)
        self.targets = np.zeros((num_envs, layout.padded_cells), dtype=bool)
        self.block_uncovered = np.zeros((num_envs, self.num_blocks + 1), dtype=np.int32)
        self.total = np.ones(num_envs, dtype=np.int32)
        self.covered = np.zeros(num_envs, dtype=np.int32)
        self.milestone_step = np.full((num_envs, len(milestones)), -1, dtype=np.int32)
        self._windows: dict[int, np.ndarray] = {}
        self._padded_cache: tuple[np.ndarray, np.ndarray] | None = None
        self._block_offsets = (np.arange(num_envs) * (self.num_blocks + 1))[:, None]
        self._cell_offsets = (np.arange(num_envs, dtype=np.int64) * layout.padded_cells)[:, None]

    def reset(self, envs: np.ndarray, targets: np.ndarray) -> None:
        """Restart the given envs with ``targets``: one ``(H, W)`` layer for all, or one per env."""
        envs = np.asarray(envs, dtype=np.int64)
        if targets.ndim == 2:
            # One layer for every env: pad and count it once (the common fixed-target case).
            padded = self._padded_layer(targets)[None]
        else:
            padded = np.pad(targets, ((0, 0), (self.layout.pad,) * 2, (self.layout.pad,) * 2))
            padded = padded.reshape(len(envs), -1)
        self.uncovered[envs] = padded
        self.targets[envs] = padded
        counts = np.zeros((len(padded), self.num_blocks + 1), dtype=np.int32)
        for i in range(len(padded)):
            counts[i] = np.bincount(self.block_ids[padded[i]], minlength=self.num_blocks + 1)
        self.block_uncovered[envs] = counts
        self.total[envs] = np.maximum(padded.sum(axis=1), 1)
        self.covered[envs] = 0
        self.milestone_step[envs] = -1

    def copy_env(self, source: CoverageTracker, env: int = 0, into: int = 0) -> None:
        """Make env ``into`` hold what env ``env`` of ``source`` (a tracker of the same layout) has covered: a
        what-if copy that can be stepped without touching the source."""
        if source.layout != self.layout or source.num_blocks != self.num_blocks:
            raise ValueError("copy_env needs a tracker of the same layout and pooling")
        for name in ("uncovered", "targets", "block_uncovered", "total", "covered", "milestone_step"):
            getattr(self, name)[into] = getattr(source, name)[env]

    def _padded_layer(self, layer: np.ndarray) -> np.ndarray:
        cached = self._padded_cache
        if cached is None or cached[0] is not layer:
            self._padded_cache = cached = (layer, self.layout.pad_layer(layer, False).reshape(-1))
        return cached[1]

    def apply_view(self, cells: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Cover the padded ``cells`` (N, F) each env sees; returns newly covered counts (N,).

        Entries equal to ``layout.padding_cell`` are no-ops, which is how callers mask envs or cells.
        """
        # Flat indices into the (N * padded cells) layer: a 1-d take is several times faster than the 2-d
        # fancy index, and only the few cells newly seen are written back.
        flat = cells + self._cell_offsets
        uncovered = self.uncovered.reshape(-1)
        seen = uncovered.take(flat)
        newly = np.count_nonzero(seen, axis=1).astype(np.int32)
        if not newly.any():
            return newly
        uncovered[flat[seen]] = False
        # Few cells are newly covered per step, so a scatter-subtract beats a bincount over every block.
        blocks = (self.block_ids.take(cells) + self._block_offsets)[seen]
        np.subtract.at(self.block_uncovered.reshape(-1), blocks, 1)
        self.covered += newly
        self._record_milestones(steps)
        return newly

    def apply_view_one(self, env: int, cells: np.ndarray, step: int) -> int:
        """:meth:`apply_view` for a single env with Python-scalar bookkeeping (the N = 1 fast path)."""
        row = self.uncovered[env]
        seen = row[cells]
        newly = int(np.count_nonzero(seen))
        if newly:
            hit = cells[seen]
            row[hit] = False
            self.block_uncovered[env] -= np.bincount(self.block_ids[hit], minlength=self.num_blocks + 1
                                                     ).astype(np.int32)
            self.covered[env] += newly
            rate = int(self.covered[env]) / int(self.total[env])
            marks = self.milestone_step[env]
            for k, milestone in enumerate(self._milestone_list):
                if marks[k] < 0 and rate >= milestone - 1e-12:
                    marks[k] = step
        return newly

    def _record_milestones(self, steps: np.ndarray) -> None:
        if not len(self.milestones):
            return
        reached = self.coverage_rate[:, None] >= self.milestones[None, :] - 1e-12
        first = reached & (self.milestone_step < 0)
        if first.any():
            self.milestone_step[first] = np.broadcast_to(steps[:, None], first.shape)[first]

    def windows(self, size: int) -> np.ndarray:
        """A strided (N, Hp-size+1, Wp-size+1, size, size) view of every size-by-size window."""
        if size not in self._windows:
            lay = self.layout
            grid = self.uncovered.reshape(self.num_envs, lay.padded_height, lay.padded_width)
            self._windows[size] = sliding_window_view(grid, (size, size), axis=(1, 2))
        return self._windows[size]

    @property
    def coverage_rate(self) -> np.ndarray:
        return self.covered / self.total

    def _unpad(self, layer: np.ndarray) -> np.ndarray:
        lay = self.layout
        grid = layer.reshape(lay.padded_height, lay.padded_width)
        return grid[lay.pad:lay.pad + lay.height, lay.pad:lay.pad + lay.width].copy()

    def uncovered_map(self, env: int) -> np.ndarray:
        """``(H, W)`` bool of env's remaining targets (a copy)."""
        return self._unpad(self.uncovered[env])

    def target_map(self, env: int) -> np.ndarray:
        """``(H, W)`` bool of env's targets this episode, covered or not (a copy)."""
        return self._unpad(self.targets[env])

    # What a learned agent may ask of coverage (the hierarchy's landmarks and flight home), without its arrays.

    def count_uncovered(self, envs: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Uncovered targets among the padded ``cells`` (R, ..., F) of each of the R ``envs``, summed over F."""
        rows = np.asarray(envs).reshape(-1, *([1] * (cells.ndim - 1)))
        return self.uncovered[rows, cells].sum(axis=-1)

    def is_target(self, cells: np.ndarray) -> np.ndarray:
        """(N,) bool: whether env i's flat cell ``cells[i]`` is one of its episode's targets (covered or not)."""
        return self.targets[np.arange(len(cells)), self.layout.flat_to_padded(cells)]

    def block_has_uncovered(self, cells: np.ndarray) -> np.ndarray:
        """(N,) bool: whether env i's pooled block around its flat cell ``cells[i]`` still holds uncovered targets."""
        blocks = self.block_ids[self.layout.flat_to_padded(cells)]
        return self.block_uncovered[np.arange(len(cells)), blocks] > 0

    def uncovered_blocks(self, env: int) -> np.ndarray:
        """(H*W,) bool per flat cell: whether its pooled block still holds uncovered targets in ``env``."""
        padded = self.layout.flat_to_padded(np.arange(self.layout.height * self.layout.width))
        return self.block_uncovered[env, self.block_ids[padded]] > 0
