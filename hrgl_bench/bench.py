"""Environment throughput benchmark: ``hrgl-bench bench env``.

Speeds are reported beside MiniGrid's ``MiniGrid-Empty-16x16-v0`` measured in the same run, because the
machines this runs on are shared and noisy: the ratio is the figure to compare.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore


@dataclass(frozen=True)
class Rate:
    name: str
    env_steps_per_s: float
    detail: str = ""


def _timed_loop(step, min_seconds: float) -> tuple[int, float]:
    """Call ``step()`` (which returns env-steps done) until ``min_seconds`` pass."""
    done, start = 0, time.perf_counter()
    while True:
        for _ in range(20):
            done += step()
        elapsed = time.perf_counter() - start
        if elapsed >= min_seconds:
            return done, elapsed


def single_env_rate(map_name: str, seconds: float, *, wrapped: bool = True) -> float:
    import gymnasium as gym

    from hrgl_bench.envs.registration import grid_env_id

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

    done, elapsed = _timed_loop(step, seconds)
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

    done, elapsed = _timed_loop(step, seconds)
    return done / elapsed


def minigrid_rate(seconds: float) -> float | None:
    """Random-action steps/s of MiniGrid-Empty-16x16-v0 through ``gym.make``; None if not installed."""
    try:
        import gymnasium as gym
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

    done, elapsed = _timed_loop(step, seconds)
    return done / elapsed


def run_env_benchmark(maps: tuple[str, ...] = ("urban", "mahan"), sizes: tuple[int, ...] = (1, 64, 1024),
                      seconds: float = 2.0) -> list[Rate]:
    from hrgl_bench.agents.dqn.learner import configure_torch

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


@dataclass(frozen=True)
class TrainingRate:
    method: str
    env_steps_per_s: float
    updates_per_s: float
    env_steps: int
    wall_time: float
    steps_to_milestone: int | None
    time_to_milestone: float | None
    final_coverage: float
    update_path_per_s: float
    """Updates/s of the largest learner inside its update path (replay sampling included)."""
    floor_per_s: float
    """Bare-torch Double-DQN updates/s of the same network and batch, measured right after (:func:`update_floor`)."""
    net: str
    """The timed learner's network, e.g. ``1339->256->256->6 @64``."""


def update_floor(in_dim: int, hidden: tuple[int, ...], num_actions: int, batch_size: int, seconds: float = 3.0,
                 device: str = "cpu") -> float:
    """Updates/s of the bare Double-DQN update in plain torch: the online argmax and target value on s', the
    online Q on s, a Huber loss, backward, fused Adam and a fused soft target update, on random tensors that
    are already on the device. It is the floor an agent's update path is measured against."""
    import copy

    import torch
    import torch.nn.functional as F

    from hrgl_bench.agents.dqn.networks import build_mlp

    generator = torch.Generator().manual_seed(0)
    online = build_mlp(in_dim, hidden, num_actions).to(device)
    target = copy.deepcopy(online).requires_grad_(False)
    optimizer = torch.optim.Adam(online.parameters(), lr=1e-4, fused=True)
    s, s2 = (torch.rand(batch_size, in_dim, generator=generator).to(device) for _ in range(2))
    action = torch.randint(0, num_actions, (batch_size, 1), generator=generator).to(device)
    reward = torch.rand(batch_size, generator=generator).to(device)
    params, targets = list(online.parameters()), list(target.parameters())

    def step() -> int:
        with torch.no_grad():
            best = online(s2).argmax(dim=1, keepdim=True)
            y = reward + 0.95 * target(s2).gather(1, best).squeeze(1)
        loss = F.huber_loss(online(s).gather(1, action).squeeze(1), y)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        with torch.no_grad():
            torch._foreach_lerp_(targets, params, 0.005)
        return 1

    step()
    done, elapsed = _timed_loop(step, seconds)
    return done / elapsed


def _timed_learner(agent):
    """The learner whose updates dominate a job: the flat DQN, or the hierarchy's low level."""
    return agent.dqn if hasattr(agent, "dqn") else agent.low


def training_rates(methods: tuple[str, ...], map_name: str = "urban", env_steps: int = 20_000,
                   num_envs: int = 8, eval_every: int = 5_000, milestone: float = 0.65,
                   params: dict[str, dict] | None = None, device: str = "cpu",
                   floor_seconds: float = 3.0) -> list[TrainingRate]:
    """Train each method once on ``map_name`` (one torch thread) and time it, evaluations included, then
    time :func:`update_floor` for its largest learner's network in the same minute.

    Every method runs with its suite's shared settings (``suites/<map>.toml``, quick profile) where that suite
    exists. The milestone columns give the first learning-curve point whose greedy evaluation reaches a mean
    coverage of ``milestone``, or None when the budget ends first.
    """
    from hrgl_bench.agents.dqn.learner import configure_torch, resolve_device
    from hrgl_bench.agents.factory import build_agent, method_config
    from hrgl_bench.experiment.train import TrainConfig, train

    configure_torch(1)
    device = resolve_device(device)
    task, suite_params = _suite_setting(map_name)
    rates = []
    for method in methods:
        own = (params or {}).get(method, suite_params.get(method, {}))
        config = method_config(method, own, 0)
        agent = build_agent(method, config, task, 0, device=device)
        result = train(agent, task, TrainConfig(total_env_steps=env_steps, num_envs=num_envs,
                                                eval_every=eval_every, eval_episodes=10))
        reached = next((p for p in result.curve if p.metrics["coverage"] >= milestone), None)
        learner = _timed_learner(agent)
        in_dim = learner.spec.flat_dim
        hidden = learner.config.hidden_sizes
        floor = update_floor(in_dim, hidden, learner.num_actions, learner.config.batch_size, floor_seconds, device)
        rates.append(TrainingRate(method, result.env_steps / result.wall_time,
                                  result.gradient_updates / result.wall_time, result.env_steps,
                                  result.wall_time, reached.env_steps if reached else None,
                                  reached.wall_time if reached else None, result.curve[-1].metrics["coverage"],
                                  learner.updates / max(learner.update_seconds, 1e-9), floor,
                                  f"{in_dim}->{'->'.join(map(str, hidden))}->{learner.num_actions} "
                                  f"@{learner.config.batch_size}"))
    return rates


def _suite_setting(map_name: str):
    """The task and per-method parameters of the map's suite (quick profile), or the registered defaults."""
    from hrgl_bench.runner.suites import UnknownNameError, load_suites

    try:
        suite = load_suites([map_name])[0]
    except UnknownNameError:
        return task_config_for_map(map_name), {}
    params = {m.base: suite.method_params(name, "quick") for name, m in suite.methods.items() if m.name == m.base}
    return suite.task, params


def format_training_rates(rates: list[TrainingRate], milestone: float = 0.65) -> str:
    lines = [f"| method | env-steps/s | updates/s | wall s | final coverage | steps to {milestone:.0%} | "
             f"wall s to {milestone:.0%} | timed learner | update path updates/s | floor updates/s | path / floor |",
             "|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|"]
    for r in rates:
        steps = f"{r.steps_to_milestone:,}" if r.steps_to_milestone is not None else f"not in {r.env_steps:,}"
        when = f"{r.time_to_milestone:.0f}" if r.time_to_milestone is not None else "-"
        lines.append(f"| {r.method} | {r.env_steps_per_s:,.0f} | {r.updates_per_s:,.0f} | {r.wall_time:.0f} | "
                     f"{r.final_coverage:.1%} | {steps} | {when} | {r.net} | {r.update_path_per_s:,.0f} | "
                     f"{r.floor_per_s:,.0f} | {r.update_path_per_s / r.floor_per_s:.0%} |")
    return "\n".join(lines)


def profile_training(method: str, map_name: str = "urban", env_steps: int = 4_000, top: int = 15) -> str:
    """cProfile of one short training run: where the time goes, by internal time."""
    import cProfile
    import io
    import pstats

    profiler = cProfile.Profile()
    profiler.enable()
    training_rates((method,), map_name, env_steps, eval_every=env_steps)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()
