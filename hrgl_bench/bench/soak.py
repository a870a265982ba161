"""Soak tests: millions of uniformly random actions through the grid core and the MuJoCo task, checking the
invariants every step (``hrgl-bench bench soak``; a short version runs in the tests).

Invariants, per env and step, within an episode:

* covered targets never fall, and stay within the episode's targets;
* the battery never rises;
* rewards are finite, and no observation holds NaN or infinity;
* every observation lies inside its space (dtype, shape and bounds);
* on the grid a step that is not an autoreset costs exactly one battery unit.

The grid soak steps N envs in lockstep with autoreset of the finished ones, and checks whole batches with
vectorised comparisons; the MuJoCo soak flies random discrete actions through the gymnasium env and checks each
observation with ``observation_space.contains``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.quadrotor.env import QuadrotorCoverageEnv

MAX_REPORTED = 5
"""Violations described in full (all are counted)."""


@dataclass
class SoakResult:
    variant: str
    map: str
    steps: int
    episodes: int
    violations: int
    seconds: float
    by_invariant: dict[str, int] = field(default_factory=dict)
    examples: list[str] = field(default_factory=list)

    def record(self, count: int, invariant: str, message: str) -> None:
        """Count ``count`` violations of ``invariant``; the first few of each are described in ``examples``."""
        if count:
            self.violations += int(count)
            seen = self.by_invariant.get(invariant, 0)
            self.by_invariant[invariant] = seen + int(count)
            if seen == 0 or len(self.examples) < MAX_REPORTED:
                self.examples.append(message)


def _batch_bounds(space: gym.spaces.Dict) -> dict[str, tuple[np.dtype, tuple[int, ...], float, float]]:
    """Each key's dtype, shape and (uniform) bounds: a whole batch is then checked by its min and max."""
    bounds = {}
    for key, box in space.spaces.items():
        low, high = np.unique(box.low), np.unique(box.high)
        if len(low) != 1 or len(high) != 1:
            raise ValueError(f"observation '{key}': the soak expects uniform bounds")
        bounds[key] = (box.dtype, box.shape, float(low[0]), float(high[0]))
    return bounds


def _check_batch(result: SoakResult, obs: dict[str, np.ndarray], bounds, num_envs: int, step: int) -> None:
    for key, (dtype, shape, low, high) in bounds.items():
        value = obs[key]
        if value.dtype != dtype or value.shape != (num_envs, *shape):
            result.record(1, "space", f"step {step}: observation '{key}' is {value.dtype} {value.shape}, space says "
                             f"{dtype} {(num_envs, *shape)}")
            continue
        lo, hi = value.min(), value.max()
        # NaN propagates through min/max, so one comparison catches NaN, infinities and out-of-bounds values.
        if not (lo >= low and hi <= high):
            bad = int((~((value >= low) & (value <= high))).sum())
            result.record(bad, "space", f"step {step}: {bad} value(s) of observation '{key}' NaN, infinite or outside "
                               f"[{low}, {high}]")


def soak_grid(map_name: str, steps: int, num_envs: int = 1024, seed: int = 0) -> SoakResult:
    """At least ``steps`` env-steps (whole batches of ``num_envs``) of uniformly random actions on ``map_name``."""
    core = GridCore(task_config_for_map(map_name), num_envs, seed=seed)
    bounds = _batch_bounds(core.observation_shape.space())
    rng = np.random.default_rng(seed)
    result = SoakResult("grid", map_name, 0, 0, 0, 0.0)
    start = time.perf_counter()
    _check_batch(result, core.reset(), bounds, num_envs, 0)
    covered, battery = core.coverage.covered.copy(), core.battery.copy()
    batches = math.ceil(steps / num_envs)
    for batch in range(1, batches + 1):
        step = core.step(rng.integers(0, core.num_actions, num_envs))
        _check_batch(result, core.observe(), bounds, num_envs, batch)
        now_covered, now_battery = core.coverage.covered, core.battery
        fell = int((now_covered < covered).sum())
        result.record(fell, "coverage", f"step {batch}: covered targets fell in {fell} env(s)")
        over = int((now_covered > core.coverage.total).sum())
        result.record(over, "coverage", f"step {batch}: more targets covered than the episode has in {over} env(s)")
        rose = int((now_battery > battery).sum())
        result.record(rose, "battery", f"step {batch}: battery rose in {rose} env(s)")
        wrong_cost = int((battery - now_battery != 1).sum())
        result.record(wrong_cost, "battery",
                      f"step {batch}: a step did not cost exactly one battery unit in {wrong_cost} env(s)")
        result.record(int((~np.isfinite(step.reward)).sum()), "reward", f"step {batch}: non-finite reward")
        done = np.flatnonzero(step.terminated | step.truncated)
        result.episodes += len(done)
        if len(done):
            # The new episodes' first observations are checked too (every reset, not only the first).
            _check_batch(result, core.reset(done), bounds, num_envs, batch)
        covered, battery = now_covered.copy(), now_battery.copy()
    result.steps = batches * num_envs
    result.seconds = time.perf_counter() - start
    return result


def soak_mujoco(map_name: str, actions: int, seed: int = 0) -> SoakResult:
    """``actions`` uniformly random discrete actions flown by the quadrotor env on ``map_name``."""
    env = QuadrotorCoverageEnv(task_config_for_map(map_name))
    rng = np.random.default_rng(seed)
    result = SoakResult("mujoco", map_name, 0, 0, 0, 0.0)
    start = time.perf_counter()
    try:
        obs, info = env.reset(seed=seed)
        _check_one(result, env, obs, 0)
        for step in range(1, actions + 1):
            before_covered, before_battery = info["coverage"], info["battery"]
            obs, reward, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
            _check_one(result, env, obs, step)
            result.record(int(info["coverage"] < before_covered), "coverage", f"action {step}: coverage fell")
            result.record(int(info["battery"] > before_battery), "battery", f"action {step}: battery rose")
            result.record(int(not math.isfinite(reward)), "reward", f"action {step}: non-finite reward {reward}")
            if terminated or truncated:
                result.episodes += 1
                obs, info = env.reset(seed=seed + result.episodes)
                _check_one(result, env, obs, step)
        result.steps = actions
    finally:
        env.close()
    result.seconds = time.perf_counter() - start
    return result


def _check_one(result: SoakResult, env: gym.Env, obs: dict[str, np.ndarray], step: int) -> None:
    finite = all(np.isfinite(v).all() for v in obs.values() if v.dtype.kind == "f")
    result.record(int(not finite), "space", f"action {step}: NaN or inf in the observation")
    result.record(int(not env.observation_space.contains(obs)), "space",
                  f"action {step}: observation outside its space")


def format_soak(results: list[SoakResult]) -> str:
    lines = ["| variant | map | steps | episodes | invariant violations | seconds |", "|---|---|---:|---:|---:|---:|"]
    lines += [f"| {r.variant} | {r.map} | {r.steps:,} | {r.episodes:,} | {r.violations} | {r.seconds:.0f} |"
              for r in results]
    for r in results:
        lines += [f"{r.variant} {r.map}: {example}" for example in r.examples]
    return "\n".join(lines)
