"""How every episode starts: its battery budget, its landing cell and (optionally) its targets.

One source for the grid core and the MuJoCo variant, so the same seed starts the same episodes in both.
Each env owns a generator (seeded ``seed + i`` as gymnasium vector envs do). Batteries and start cells are
drawn from it in banks of :data:`BANK` at a time, so that resetting many envs in one batched step is a gather
rather than two generator calls per env; a single env and env ``i`` of a batch with the same seed still
draw identical episodes, because both consume their generator in the same banks.
"""

from __future__ import annotations

import numpy as np

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.maps.generator import sample_targets
from hrgl_bench.maps.gridmap import GridMap

BANK = 64


class EpisodeStarts:
    """Per-env episode draws for ``num_envs`` envs of one task."""

    def __init__(self, config: TaskConfig, gmap: GridMap, num_envs: int):
        self.config = config
        self.map = gmap
        self.num_envs = num_envs
        self.landing_cells = start_cells(config, gmap)
        self._battery = np.zeros((num_envs, BANK), dtype=np.int32)
        self._start = np.zeros((num_envs, BANK), dtype=np.int64)
        self._used = np.full(num_envs, BANK, dtype=np.int64)
        self.rngs = [np.random.default_rng() for _ in range(num_envs)]

    def seed(self, seed: int | np.random.SeedSequence | None) -> None:
        """An int seeds env i with ``seed + i`` (gymnasium's vector-env convention, so a single env seeded
        ``seed + i`` replays env i of a batch); a ``SeedSequence`` gives env i its i-th spawned child (the
        benchmark's independent streams, :mod:`hrgl_bench.seeding`); None draws fresh entropy."""
        if seed is None:
            seed = np.random.SeedSequence()
        if isinstance(seed, np.random.SeedSequence):
            # The i-th child by its key, not by seed.spawn(), so reseeding with the same sequence replays.
            self.rngs = [np.random.default_rng(np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, i)))
                         for i in range(self.num_envs)]
        else:
            self.rngs = [np.random.default_rng(seed + i) for i in range(self.num_envs)]
        self._used[:] = BANK

    def _refill(self, envs: np.ndarray) -> None:
        lo, hi = self.config.battery_range
        for i in envs.tolist():
            rng = self.rngs[i]
            self._battery[i] = rng.integers(lo, hi + 1, size=BANK)
            self._start[i] = rng.integers(len(self.landing_cells), size=BANK)
        self._used[envs] = 0

    def draw(self, envs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(battery budgets, start cells) for the given envs' next episodes."""
        empty = envs[self._used[envs] >= BANK]
        if len(empty):
            self._refill(empty)
        slot = self._used[envs]
        self._used[envs] += 1
        return self._battery[envs, slot], self.landing_cells[self._start[envs, slot]]

    def targets(self, envs: np.ndarray) -> np.ndarray:
        """The map's targets, or with ``random_targets`` one freshly generated layer per env."""
        if not self.config.random_targets:
            return self.map.target
        return np.stack([sample_targets(self.map, self.rngs[i], self.config.target_fraction,
                                        self.config.sensor_half_size, line_of_sight=self.config.line_of_sight)
                         for i in envs.tolist()])


def start_cells(config: TaskConfig, gmap: GridMap) -> np.ndarray:
    """Flat cells an episode may start on: the fixed ``config.start_cell``, else every landing cell."""
    if config.start_cell is not None:
        row, col = config.start_cell
        return np.array([row * gmap.shape[1] + col], dtype=np.int64)
    return np.flatnonzero(gmap.landing)
