"""The training loop shared by every learning agent: N envs in lockstep, one forward pass per step."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hrgl_bench.agents.base import GridState
from hrgl_bench.agents.factory import build_agent
from hrgl_bench.agents.hierarchy.pretrain import PRETRAIN_ENVS, PRETRAIN_SEED
from hrgl_bench.agents.registry import BASELINE_HIERARCHY
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore, StepResult
from hrgl_bench.experiment.budget import TrainConfig
from hrgl_bench.experiment.evaluate import read_diagnostics, run_episodes, summarise
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.rollout import Began, rollout
from hrgl_bench.seeding import stream


class LearningAgent(Protocol):
    name: str
    learns: bool

    def begin_episodes(self, state: GridState, envs: np.ndarray) -> None: ...
    def act(self, obs: dict[str, np.ndarray], state: GridState, explore: bool = False) -> np.ndarray: ...
    def observe(self, obs: dict[str, np.ndarray], actions: np.ndarray, result: StepResult,
                next_obs: dict[str, np.ndarray], state: GridState) -> None: ...
    def update(self) -> dict[str, float] | None: ...
    @property
    def env_steps(self) -> int: ...
    @property
    def gradient_updates(self) -> int: ...


@dataclass
class CurvePoint:
    env_steps: int
    wall_time: float
    metrics: dict[str, float]


@dataclass
class TrainResult:
    curve: list[CurvePoint] = field(default_factory=list)
    wall_time: float = 0.0
    env_steps: int = 0
    gradient_updates: int = 0
    train_episodes: int = 0


def evaluate(agent, config: TaskConfig, episodes: int, num_envs: int, seed: int | np.random.SeedSequence,
             gmap: GridMap | None = None) -> dict[str, float]:
    core = GridCore(config, min(num_envs, episodes), seed=seed, gmap=gmap)
    log = run_episodes(agent, core, episodes, explore=False)
    return {**summarise(log, config.milestones, config.max_episode_steps), **read_diagnostics(agent, core)}


def train(agent: LearningAgent, config: TaskConfig, train_config: TrainConfig,
          on_point: Callable[[CurvePoint], None] | None = None, gmap: GridMap | None = None) -> TrainResult:
    """Train ``agent`` for ``train_config.total_env_steps`` transitions, evaluating along the way.

    The training envs and the learning-curve episodes draw from the seed's own streams
    (:mod:`hrgl_bench.seeding`): disjoint across seeds, and the same curve episodes for every method of a
    seed. ``gmap`` overrides ``config.map`` with a ready map (tests and generated maps)."""
    core = GridCore(config, train_config.num_envs, seed=stream(train_config.seed, "train-envs"), gmap=gmap)
    eval_seed = stream(train_config.seed, "curve-eval")
    result = TrainResult()
    start = time.perf_counter()
    steps = 0

    def checkpoint_curve() -> None:
        metrics = evaluate(agent, config, train_config.eval_episodes, train_config.eval_envs, eval_seed, gmap)
        point = CurvePoint(steps, time.perf_counter() - start, metrics)
        result.curve.append(point)
        if on_point is not None:
            on_point(point)

    if train_config.total_env_steps > 0:
        checkpoint_curve()
        next_eval = train_config.eval_every
        for event in rollout(agent, core, explore=True, copy_obs=True):
            if isinstance(event, Began):
                continue
            agent.observe(event.obs, event.actions, event.result, event.next_obs, core)
            agent.update()
            steps += core.num_envs
            result.train_episodes += len(event.finished)
            if steps >= train_config.total_env_steps:
                break
            if steps >= next_eval:
                checkpoint_curve()
                next_eval += train_config.eval_every
    checkpoint_curve()
    result.wall_time = time.perf_counter() - start
    result.env_steps = steps
    result.gradient_updates = agent.gradient_updates
    return result


PretrainProgress = Callable[[int, int], None]
"""Called with (env steps done, env steps in all) as the shared low level pretrains."""

PRETRAIN_REPORTS = 40
"""How many times a pretraining reports its progress (about every 2.5% of it)."""


def pretrain_low_level(task: TaskConfig, config, on_progress: PretrainProgress | None = None) -> dict[str, Any]:
    """Train a hierarchy's low level for ``config.pretrain_low_steps`` env steps on random subgoals (see
    :mod:`hrgl_bench.agents.hierarchy.pretrain`); returns its weights (online and target networks and the
    optimiser state) and counters. ``on_progress`` hears of it :data:`PRETRAIN_REPORTS` times, and at the end."""
    steps = config.pretrain_low_steps
    own = dataclasses.replace(config, method=BASELINE_HIERARCHY, seed=PRETRAIN_SEED, random_subgoal_steps=steps + 1,
                              pretrain_low_steps=0)
    core = GridCore(task, PRETRAIN_ENVS, seed=stream(PRETRAIN_SEED, "pretrain"))
    agent = build_agent(BASELINE_HIERARCHY, own, task, PRETRAIN_SEED, core=core)
    done_steps, every = 0, max(core.num_envs, steps // PRETRAIN_REPORTS)
    if steps > 0:
        for event in rollout(agent, core, explore=True, copy_obs=True):
            if isinstance(event, Began):
                continue
            agent.observe(event.obs, event.actions, event.result, event.next_obs, core)
            agent.low.maybe_update()  # the low level only: the high level here just explores
            done_steps += core.num_envs
            if on_progress is not None and done_steps % every < core.num_envs and done_steps < steps:
                on_progress(done_steps, steps)
            if done_steps >= steps:
                break
    if on_progress is not None:
        on_progress(done_steps, steps)
    state = agent.low.state_dict()
    return {"online": state["online"], "target": state["target"], "optimizer": state["optimizer"],
            "env_steps": done_steps, "updates": agent.low.updates}



def train_sb3(agent, config: TaskConfig, train_config: TrainConfig,
              on_point: Callable[[CurvePoint], None] | None = None, gmap: GridMap | None = None) -> TrainResult:
    """:func:`train` for the ``sb3`` method (:class:`~hrgl_bench.agents.sb3.MaskablePPOAgent`): SB3's own loop,
    ``learn``, on the SB3 adapter of the task, with what :func:`train` gives every other learner: the same
    budget (stopped at exactly ``total_env_steps``; the unfinished last rollout is not trained on), the seed's
    training-env stream and the same learning-curve episodes at the same env steps."""
    agent.attach(agent.training_env(train_config.num_envs, config, seed=stream(train_config.seed, "train-envs"),
                                    gmap=gmap))
    eval_seed = stream(train_config.seed, "curve-eval")
    result = TrainResult()
    start = time.perf_counter()

    def checkpoint_curve(steps: int) -> None:
        metrics = evaluate(agent, config, train_config.eval_episodes, train_config.eval_envs, eval_seed, gmap)
        point = CurvePoint(steps, time.perf_counter() - start, metrics)
        result.curve.append(point)
        if on_point is not None:
            on_point(point)

    checkpoint_curve(0)
    schedule = _CurveSchedule(train_config, checkpoint_curve)
    agent.learn(train_config.total_env_steps, schedule.after_step)
    result.env_steps = agent.env_steps
    checkpoint_curve(result.env_steps)
    result.wall_time = time.perf_counter() - start
    result.gradient_updates = agent.gradient_updates
    result.train_episodes = schedule.episodes
    return result


@dataclass
class _CurveSchedule:
    """When SB3's loop stops and evaluates: called after each of its vector steps with the env steps so far."""

    train_config: TrainConfig
    evaluate: Callable[[int], None]
    episodes: int = 0
    next_eval: int = 0

    def __post_init__(self) -> None:
        self.next_eval = self.train_config.eval_every

    def after_step(self, steps: int, dones: np.ndarray) -> bool:
        """Whether to go on (False stops ``learn`` at once, as :func:`train` stops at its budget)."""
        self.episodes += int(np.count_nonzero(dones))
        if steps >= self.train_config.total_env_steps:
            return False
        if steps >= self.next_eval:
            self.evaluate(steps)
            self.next_eval += self.train_config.eval_every
        return True
