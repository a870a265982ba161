"""The short soak: random actions through the grid core and the MuJoCo env hold every invariant; and the soak's
checks do catch a broken invariant (so a clean soak means something)."""

from __future__ import annotations

import numpy as np

from hrgl_bench.bench.soak import soak_grid, soak_mujoco
from hrgl_bench.envs.grid.core import GridCore


def test_short_grid_soak_holds_every_invariant():
    for name in ("urban", "mahan"):
        result = soak_grid(name, 40_000, num_envs=256, seed=1)
        assert result.steps == 40_192 and result.episodes > 100
        assert result.violations == 0, result.examples


def test_short_mujoco_soak_holds_every_invariant():
    result = soak_mujoco("urban", 150, seed=2)
    assert result.steps == 150 and result.episodes >= 1
    assert result.violations == 0, result.examples


def test_the_soak_catches_broken_invariants(monkeypatch):
    real_step, real_observe = GridCore.step, GridCore.observe

    def leaky_step(self, actions, active=None, *, checked=False):
        result = real_step(self, actions, active, checked=checked)
        self.battery[0] += 3  # a battery that rises
        self.coverage.covered[1] -= 1  # coverage that falls (unless env 1 just covered a new target)
        return result

    def nan_observe(self):
        obs = real_observe(self)
        obs["battery"][2, 0] = np.nan
        obs["position"][3, 0] = 1.5
        return obs

    monkeypatch.setattr(GridCore, "step", leaky_step)
    monkeypatch.setattr(GridCore, "observe", nan_observe)
    result = soak_grid("urban", 64 * 30, num_envs=64, seed=0)
    # Every batched step: env 0's battery rose (and so did not cost one unit), two observation values are bad.
    assert result.by_invariant["battery"] >= 2 * 30 and result.by_invariant["space"] >= 2 * 30
    assert result.by_invariant["coverage"] >= 10
    text = " ".join(result.examples)
    assert "battery rose" in text and "'battery'" in text and "'position'" in text and "covered targets fell" in text
