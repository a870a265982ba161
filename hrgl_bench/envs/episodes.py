"""How every episode starts: its battery budget, its landing cell and (optionally) its targets.

One source for the grid core and the MuJoCo variant, so the same seed starts the same episodes in both.
Each env owns a generator (seeded ``seed + i`` as gymnasium vector envs do). Batteries and start cells are
drawn from it in banks of :data:`BANK` at a time, so that resetting many envs in one batched step is a gather
rather than two generator calls per env; a single env and env ``i`` of a batch with the same seed still
draw identical episodes, because both consume their generator in the same banks.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.maps.generator import sample_targets
from hrgl_bench.maps.gridmap import GridMap

BANK = 64

SeedArg = int | Sequence[int | None] | np.random.SeedSequence | None
"""What a reset's ``seed`` may be (see :meth:`EpisodeStarts.seed`)."""


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def per_env_seeds(seed: Any, num_envs: int) -> list[int | None]:
    """``seed`` checked as one seed per env: a list (or tuple, or 1-d integer array) of ``num_envs`` ints >= 0
    or None; ``TypeError`` or ``ValueError`` naming the value otherwise."""
    if isinstance(seed, np.ndarray):
        seed = seed.tolist() if seed.ndim == 1 and seed.dtype.kind in "iu" else seed
    if isinstance(seed, str | bytes) or not isinstance(seed, Sequence):
        raise TypeError(f"seed must be an int, a list of {num_envs} ints (or None), a SeedSequence or None, "
                        f"got {seed!r} ({type(seed).__name__})")
    if len(seed) != num_envs:
        raise ValueError(f"seed lists one seed per env: expected {num_envs}, got {len(seed)} in {list(seed)!r}")
    for i, one in enumerate(seed):
        if one is not None and not (_is_int(one) and one >= 0):
            raise ValueError(f"seed[{i}] must be an int >= 0 or None, got {one!r}")
    return [None if one is None else int(one) for one in seed]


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

    def seed(self, seed: SeedArg) -> None:
        """An int seeds env i with ``seed + i`` (gymnasium's vector-env convention, so a single env seeded
        ``seed + i`` replays env i of a batch); a list gives env i ``seed[i]``, where None leaves that env's
        generator as it is (as gymnasium's ``SyncVectorEnv`` passes ``seed=None`` to that env's reset); a
        ``SeedSequence`` gives env i its i-th spawned child (the benchmark's independent streams,
        :mod:`hrgl_bench.seeding`); None draws fresh entropy."""
        if seed is None:
            seed = np.random.SeedSequence()
        if isinstance(seed, np.random.SeedSequence):
            # The i-th child by its key, not by seed.spawn(), so reseeding with the same sequence replays.
            self.rngs = [np.random.default_rng(np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, i)))
                         for i in range(self.num_envs)]
            self._used[:] = BANK
            return
        if _is_int(seed):
            seed = [int(seed) + i for i in range(self.num_envs)]
        for i, one in enumerate(per_env_seeds(seed, self.num_envs)):
            if one is not None:
                self.rngs[i] = np.random.default_rng(one)
                # The drawn bank came from the old generator: draw the next episode from the new one.
                self._used[i] = BANK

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
