"""Exact-resume files of a single :class:`DoubleDQN`: weights, config, optimiser, counters, RNG states and,
optionally, the replay buffer.

The file format, its atomic writer and its reader are :mod:`hrgl_bench.storage`'s (tensors and JSON, read with
``torch.load(weights_only=True)``: loading never runs code); this module only decides what goes in. Benchmark
agents are saved and loaded by :func:`hrgl_bench.experiment.job.save_agent` /
:func:`~hrgl_bench.experiment.job.load_agent`.

Loading into an agent first checks that the checkpoint was made for the same observation layout,
action count and network architecture, and raises :class:`CheckpointMismatchError` naming each
difference; a silent shape error deep in ``load_state_dict`` is what this replaces.
"""

from __future__ import annotations

import os
import random
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hrgl_bench.agents.dqn.learner import ARCHITECTURE_FIELDS, DoubleDQN, DQNConfig
from hrgl_bench.agents.dqn.networks import ObsSpec
from hrgl_bench.storage import read_checkpoint as read_checkpoint_file
from hrgl_bench.storage import write_checkpoint

KIND = "double_dqn"


class CheckpointMismatchError(ValueError):
    """A checkpoint does not fit the agent it is being loaded into; ``problems`` lists each difference."""

    def __init__(self, path: Path, problems: list[str], saved_spec: ObsSpec, agent_spec: ObsSpec) -> None:
        self.path = path
        self.problems = problems
        lines = [f"checkpoint {path} does not fit this agent:"]
        lines += [f"  - {problem}" for problem in problems]
        lines += [f"  checkpoint obs spec: {saved_spec.describe()}", f"  agent obs spec:      {agent_spec.describe()}"]
        super().__init__("\n".join(lines))


@dataclass(frozen=True)
class CheckpointInfo:
    """What a load restored."""

    path: Path
    env_steps: int
    updates: int
    replay_restored: bool
    extra: dict[str, Any]


def _global_rng_state() -> dict[str, Any]:
    return {"python": random.getstate(), "numpy": np.random.get_state(legacy=False), "torch": torch.get_rng_state()}


def _restore_global_rng(state: dict[str, Any]) -> None:
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    torch.set_rng_state(state["torch"])


def save_checkpoint(
    path: str | os.PathLike[str],
    agent: DoubleDQN,
    *,
    include_replay: bool = False,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Writes ``agent`` to ``path`` atomically and returns the path.

    ``include_replay`` is needed for a bit-exact resume of training (it can be hundreds of MB).
    ``extra`` is caller state stored alongside (runner counters, env seeds): tensors, numpy arrays and plain
    python values (see :mod:`hrgl_bench.storage`).
    """
    payload = {
        "obs_spec": agent.spec.to_dict(),
        "num_actions": agent.num_actions,
        "config": agent.config.to_dict(),
        "agent": agent.state_dict(),
        "replay": agent.replay.state_dict() if include_replay else None,
        "global_rng": _global_rng_state(),
        "extra": dict(extra or {}),
    }
    return write_checkpoint(path, KIND, payload)


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The raw payload (CPU tensors); :class:`~hrgl_bench.storage.CheckpointError` for any other file."""
    return read_checkpoint_file(path, KIND)


def compatibility_problems(payload: dict[str, Any], agent: DoubleDQN, strict_config: bool) -> list[str]:
    """Every way the checkpoint's layout, action count or config differs from ``agent``'s."""
    saved_spec = ObsSpec.from_dict(payload["obs_spec"])
    problems = saved_spec.differences(agent.spec, mine="checkpoint", theirs="agent")
    if int(payload["num_actions"]) != agent.num_actions:
        problems.append(f"num_actions: {payload['num_actions']} in checkpoint, {agent.num_actions} in agent")
    saved_config = DQNConfig.from_dict(payload["config"])
    checked = [f.name for f in fields(DQNConfig)] if strict_config else list(ARCHITECTURE_FIELDS)
    for name in checked:
        saved_value, agent_value = getattr(saved_config, name), getattr(agent.config, name)
        if saved_value != agent_value:
            problems.append(f"config.{name}: {saved_value!r} in checkpoint, {agent_value!r} in agent")
    return problems


def load_checkpoint(
    path: str | os.PathLike[str],
    agent: DoubleDQN,
    *,
    strict_config: bool = True,
    load_replay: bool = True,
    restore_global_rng: bool = False,
) -> CheckpointInfo:
    """Restores ``agent`` in place from ``path``.

    The observation spec, action count and architecture fields must always match.
    ``strict_config`` additionally requires every other config field to match, which is what an
    exact resume needs; pass False to, say, evaluate or fine-tune with another learning rate (the
    saved optimiser state is still loaded, and the agent's own config stays in force).
    ``restore_global_rng`` also resets python/numpy/torch global RNGs to their state at save time,
    for runners that draw from them; the agent's own generators are always restored.
    """
    source = Path(path)
    return _apply(read_checkpoint(source), source, agent, strict_config, load_replay, restore_global_rng)


def _apply(
    payload: dict[str, Any],
    source: Path,
    agent: DoubleDQN,
    strict_config: bool,
    load_replay: bool,
    restore_global_rng: bool,
) -> CheckpointInfo:
    problems = compatibility_problems(payload, agent, strict_config)
    replay_restored = load_replay and payload["replay"] is not None
    if replay_restored and int(payload["replay"]["capacity"]) != agent.replay.capacity:
        saved_capacity = payload["replay"]["capacity"]
        problems.append(f"replay capacity: {saved_capacity} in checkpoint, {agent.replay.capacity} in agent")
    if problems:
        raise CheckpointMismatchError(source, problems, ObsSpec.from_dict(payload["obs_spec"]), agent.spec)
    agent.load_state_dict(payload["agent"])
    if not strict_config:
        # A deliberately different config keeps its own learning rate over the saved one.
        for group in agent.optimizer.param_groups:
            group["lr"] = agent.config.lr
    if replay_restored:
        agent.replay.load_state_dict(payload["replay"])
    if restore_global_rng:
        _restore_global_rng(payload["global_rng"])
    return CheckpointInfo(source, agent.env_steps, agent.updates, replay_restored, payload["extra"])


def load_dqn(
    path: str | os.PathLike[str], device: torch.device | str = "cpu", load_replay: bool = False
) -> DoubleDQN:
    """Builds a fresh agent from the spec, action count and config stored in ``path``, then loads it."""
    source = Path(path)
    payload = read_checkpoint(source)
    agent = DoubleDQN(
        ObsSpec.from_dict(payload["obs_spec"]),
        int(payload["num_actions"]),
        DQNConfig.from_dict(payload["config"]),
        device=device,
    )
    _apply(payload, source, agent, strict_config=True, load_replay=load_replay, restore_global_rng=False)
    return agent
