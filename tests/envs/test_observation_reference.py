"""The observation builder against a slow reference written from the documented layout, on every shipped map,
through both ways of cutting the static crops (per-position table and strided gather)."""

from __future__ import annotations

import numpy as np
import pytest

import hrgl_bench.envs.observation as observation
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.maps.shipped import SHIPPED_MAPS


def reference_observation(core: GridCore, env: int) -> dict[str, np.ndarray]:
    gmap, config = core.map, core.config
    h, w = gmap.shape
    r, c = core.cell_of(env)
    uncovered = core.coverage.uncovered_map(env)
    layers = [(gmap.obstacle, 1.0), (gmap.nfz, 1.0), (gmap.landing, 0.0), (uncovered, 0.0)]
    half = config.local_size // 2
    local = np.zeros((4, config.local_size, config.local_size), dtype=np.uint8)
    for i in range(config.local_size):
        for j in range(config.local_size):
            rr, cc = r + i - half, c + j - half
            inside = 0 <= rr < h and 0 <= cc < w
            for k, (layer, pad) in enumerate(layers):
                local[k, i, j] = layer[rr, cc] if inside else pad
    g = config.global_pool
    gh, gw = -(-h // g), -(-w // g)
    glob = np.zeros((5, gh, gw), dtype=np.float32)
    for bi in range(gh):
        for bj in range(gw):
            for k, (layer, pad) in enumerate(layers):
                values = [layer[rr, cc] if rr < h and cc < w else pad
                          for rr in range(bi * g, bi * g + g) for cc in range(bj * g, bj * g + g)]
                glob[k, bi, bj] = np.float32(sum(float(v) for v in values) / (g * g))
    glob[4, r // g, c // g] = 1.0
    battery = np.array([core.battery[env] / config.battery_range[1]], dtype=np.float32)
    position = np.array([r / (h - 1), c / (w - 1)], dtype=np.float32)
    return {"local": local, "global": glob, "battery": battery, "position": position}


@pytest.mark.parametrize("table", [True, False])
@pytest.mark.parametrize("name", SHIPPED_MAPS)
def test_observations_equal_the_reference(name: str, table: bool, monkeypatch) -> None:
    if not table:
        monkeypatch.setattr(observation, "STATIC_TABLE_BYTES", 0)
    core = GridCore(task_config_for_map(name, random_targets=True), 3, seed=5)
    assert (core.observer._static_local is not None) == table
    rng = np.random.default_rng(0)
    obs = core.reset()
    for step in range(40):
        if step % 13 == 0:
            for env in range(core.num_envs):
                expected = reference_observation(core, env)
                one = core.observe_one(env)
                for key, value in expected.items():
                    np.testing.assert_allclose(obs[key][env], value, rtol=0, atol=1e-6, err_msg=f"{key} {step}")
                    # The single env's path gives the batched row bit for bit, in arrays of its own.
                    np.testing.assert_array_equal(one[key], obs[key][env], err_msg=f"one {key} {step}")
                    assert one[key].dtype == obs[key].dtype and not np.shares_memory(one[key], obs[key])
        core.step(rng.integers(core.num_actions, size=core.num_envs), active=~core.done)
        done = np.flatnonzero(core.done)
        if len(done):
            core.reset(done, observe=False)
        obs = core.observe()
