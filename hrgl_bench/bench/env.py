"""Environment throughput benchmark: ``hrgl-bench bench env``.

Speeds are reported beside MiniGrid's ``MiniGrid-Empty-16x16-v0`` measured in the same run, because the
machines this runs on are shared and noisy: the ratio is the figure to compare.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from hrgl_bench.bench.timing import timed_loop
from hrgl_bench.compute import configure_torch
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.registration import grid_env_id


@dataclass(frozen=True)
class Rate:
    name: str
    env_steps_per_s: float
    detail: str = ""


def single_env_rate(map_name: str, seconds: float, *, wrapped: bool = True) -> float:
    env = gym.make(grid_env_id(map_name)) if wrapped else gym.make(grid_env_id(map_name)).unwrapped
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, env.action_space.n, size=4096).tolist()
    state = {"i": 0}

    def step() -> int:
        i = state["i"] = (state["i"] + 1) % len(actions)
        _, _, terminated, truncated, _ = env.step(actions[i])
        if terminated or truncated:
            env.reset()
        return 1

    done, elapsed = timed_loop(step, seconds)
    return done / elapsed


def batched_rate(map_name: str, num_envs: int, seconds: float) -> float:
    """Env-steps/s of the batched core with next-step autoreset and full observations every step."""
    core = GridCore(task_config_for_map(map_name), num_envs, seed=0)
    core.reset()
    rng = np.random.default_rng(0)
    pool = rng.integers(0, core.num_actions, size=(64, num_envs))
    state = {"i": 0}

    def step() -> int:
        state["i"] = (state["i"] + 1) % len(pool)
        if core.done.any():
            core.reset(np.flatnonzero(core.done), observe=False)
        core.step(pool[state["i"]])
        core.observe()
        return num_envs

    done, elapsed = timed_loop(step, seconds)
    return done / elapsed


def minigrid_rate(seconds: float) -> float | None:
    """Random-action steps/s of MiniGrid-Empty-16x16-v0 through ``gym.make``; None if not installed."""
    try:
        # Optional (the `bench` extra), and imported only here: importing it registers MiniGrid's ids.
        import minigrid  # noqa: F401
    except ImportError:
        return None
    env = gym.make("MiniGrid-Empty-16x16-v0")
    env.reset(seed=0)
    env.action_space.seed(0)

    def step() -> int:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
        return 1

    done, elapsed = timed_loop(step, seconds)
    return done / elapsed


def run_env_benchmark(maps: tuple[str, ...] = ("urban", "mahan"), sizes: tuple[int, ...] = (1, 64, 1024),
                      seconds: float = 2.0) -> list[Rate]:
    configure_torch(1)
    rates: list[Rate] = []
    reference = minigrid_rate(seconds)
    if reference is not None:
        rates.append(Rate("MiniGrid-Empty-16x16-v0 (gym.make, reference)", reference))
    for name in maps:
        single = single_env_rate(name, seconds)
        ratio = f"{single / reference:.1f}x MiniGrid" if reference else ""
        rates.append(Rate(f"{name}: single env (gym.make)", single, ratio))
        for n in sizes:
            rates.append(Rate(f"{name}: batched core N={n}", batched_rate(name, n, seconds)))
    return rates


def format_rates(rates: list[Rate]) -> str:
    lines = ["| measure | env-steps/s | note |", "|---|---:|---|"]
    lines += [f"| {r.name} | {r.env_steps_per_s:,.0f} | {r.detail} |" for r in rates]
    return "\n".join(lines)


