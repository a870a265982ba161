"""Training throughput benchmark: ``hrgl-bench bench train``.

Each method trains once on a map with its suite's settings, and its largest learner's update path is set
against the bare-torch floor of the same network and batch (:func:`update_floor`), measured in the same minute.
"""

from __future__ import annotations

import copy
import cProfile
import io
import pstats
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from hrgl_bench.agents.dqn.networks import build_mlp
from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.bench.timing import timed_loop
from hrgl_bench.compute import configure_torch, resolve_device
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.experiment.budget import TrainConfig
from hrgl_bench.experiment.train import train
from hrgl_bench.runner.suites import UnknownNameError, load_suites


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
    done, elapsed = timed_loop(step, seconds)
    return done / elapsed


def _timed_learner(agent):
    """The learner whose updates dominate a job: the first of the agent's ``learners()`` (the flat DQN, or the
    hierarchy's low level)."""
    return next(iter(agent.learners().values()))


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
    profiler = cProfile.Profile()
    profiler.enable()
    training_rates((method,), map_name, env_steps, eval_every=env_steps)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()
