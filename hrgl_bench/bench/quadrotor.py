"""Quadrotor benchmark (``hrgl-bench bench quadrotor``): raw ``mj_step`` rate and the env's real-time factor.

For each map's scene, as the env builds it when it does not render (no target geoms), one run measures:

* ``raw``: ``mujoco.mj_step`` called once per physics step from Python, the vehicle hovering on a constant
  thrust: what any Python loop over this scene pays for the physics alone;
* ``raw_batched``: the same steps in ``mj_step(m, d, nstep)`` calls of one control period each: the physics
  with no Python between steps;
* ``env``: :class:`~hrgl_bench.envs.quadrotor.env.QuadrotorCoverageTask` flying uniformly random discrete actions
  (controller, energy, contacts, fault checks, coverage ray casts and episode resets included), counted in
  simulated physics steps. Its flight loop is compiled and calls MuJoCo's C ``mj_step`` itself, so it pays no
  Python per physics step, while ``raw`` pays one Python call per step; ``raw_batched`` is the fairer floor.

The real-time factor is simulated seconds per wall-clock second on one core; the overhead is the env's wall time
per physics step over the raw one, minus 1. The machines this runs on are shared, so measurements alternate in
short rounds and the median round is reported.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.quadrotor.config import QuadrotorConfig
from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask
from hrgl_bench.maps.shipped import SHIPPED_MAPS

GOALS = {"urban": 200.0, "metropolis": 100.0}
"""Real-time factor goals per map; the overhead goal is :data:`OVERHEAD_GOAL`."""
OVERHEAD_GOAL = 0.25


@dataclass(frozen=True)
class QuadrotorRate:
    """One map's figures: wall seconds per physics step for each measure, and what follows from them."""

    map: str
    timestep: float
    control_period: int
    raw_step: float
    raw_batched_step: float
    env_step: float
    geoms: int

    @property
    def raw_steps_per_s(self) -> float:
        return 1.0 / self.raw_step

    @property
    def raw_real_time(self) -> float:
        return self.timestep / self.raw_step

    @property
    def env_real_time(self) -> float:
        return self.timestep / self.env_step

    @property
    def overhead(self) -> float:
        """Env over raw single-step physics."""
        return self.env_step / self.raw_step - 1.0

    @property
    def overhead_batched(self) -> float:
        """Env over raw physics stepped one control period per call."""
        return self.env_step / self.raw_batched_step - 1.0


def _hovering(task: QuadrotorCoverageTask) -> None:
    """Reset the task's vehicle to a hover and hold the hover thrusts in ``ctrl`` (no controller runs)."""
    task.reset()
    task.follower.step()


def raw_step_time(task: QuadrotorCoverageTask, steps: int, nstep: int = 1) -> float:
    """Wall seconds per physics step of bare ``mj_step`` on the task's model, ``nstep`` steps per call."""
    _hovering(task)
    model, data, step = task.model, task.data, mujoco.mj_step
    calls = max(1, steps // nstep)
    start = time.perf_counter()
    if nstep == 1:
        for _ in range(calls):
            step(model, data)
    else:
        for _ in range(calls):
            step(model, data, nstep)
    return (time.perf_counter() - start) / (calls * nstep)


def env_step_time(task: QuadrotorCoverageTask, rng: np.random.Generator, actions: int) -> float:
    """Wall seconds per simulated physics step of the env flying ``actions`` random discrete actions."""
    timestep = float(task.model.opt.timestep)
    simulated = 0.0
    if task.done[0]:
        task.reset()
    clock = float(task.data.time)
    start = time.perf_counter()
    for _ in range(actions):
        _, terminated, truncated = task.step_one(int(rng.integers(task.num_actions)))
        if terminated or truncated:
            simulated += float(task.data.time) - clock
            task.reset()
            clock = 0.0
    simulated += float(task.data.time) - clock
    elapsed = time.perf_counter() - start
    return elapsed / max(simulated / timestep, 1.0)


def measure_map(map_name: str, seconds: float = 2.0, quadrotor: QuadrotorConfig | None = None,
                seed: int = 0) -> QuadrotorRate:
    """Alternate raw and env rounds for about ``seconds`` in total; medians of the rounds."""
    quad = quadrotor or QuadrotorConfig()
    task = QuadrotorCoverageTask(task_config_for_map(map_name), quad, seed=seed)
    rng = np.random.default_rng(seed)
    raw_steps = 4000
    actions = 8
    raw, batched, env = [], [], []
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline or len(env) < 3:
        raw.append(raw_step_time(task, raw_steps))
        batched.append(raw_step_time(task, raw_steps, quad.control_period))
        task.reset()
        env.append(env_step_time(task, rng, actions))
    return QuadrotorRate(map_name, float(task.model.opt.timestep), quad.control_period, statistics.median(raw),
                         statistics.median(batched), statistics.median(env), int(task.model.ngeom))


def run_quadrotor_benchmark(maps: tuple[str, ...] = SHIPPED_MAPS, seconds: float = 2.0,
                            quadrotor: QuadrotorConfig | None = None) -> list[QuadrotorRate]:
    return [measure_map(name, seconds, quadrotor) for name in maps]


def format_quadrotor_rates(rates: list[QuadrotorRate]) -> str:
    """A Markdown table of the figures, with the goals that apply."""
    lines = ["| map | geoms | raw mj_step/s | raw real time | env real time | goal | overhead vs raw "
             "| overhead vs batched raw |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rates:
        goal = GOALS.get(r.map)
        lines.append(f"| {r.map} | {r.geoms} | {r.raw_steps_per_s:,.0f} | {r.raw_real_time:,.0f}x "
                     f"| {r.env_real_time:,.0f}x | {f'{goal:.0f}x' if goal else '-'} | {r.overhead:+.0%} "
                     f"| {r.overhead_batched:+.0%} |")
    if rates:
        lines.append(f"\nphysics timestep {rates[0].timestep * 1e3:g} ms, controller every "
                     f"{rates[0].control_period} physics steps; overhead goal <= {OVERHEAD_GOAL:.0%}")
    return "\n".join(lines)
