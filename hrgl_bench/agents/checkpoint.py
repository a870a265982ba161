"""One-file checkpoints of a :class:`DoubleDQN`: weights, config, optimiser, counters, RNG states and,
optionally, the replay buffer.

Files are written atomically (a temp file in the same directory, fsync, ``os.replace``), so a run
killed mid-save leaves the previous checkpoint intact. Everything inside is tensors or plain python
values, so loading uses ``torch.load(weights_only=True)`` and never unpickles arbitrary objects.

Loading into an agent first checks that the checkpoint was made for the same observation layout,
action count and network architecture, and raises :class:`CheckpointMismatchError` naming each
difference; a silent shape error deep in ``load_state_dict`` is what this replaces.
"""

from __future__ import annotations

import contextlib
import os
import random
import tempfile
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hrgl_bench.agents.dqn import ARCHITECTURE_FIELDS, DoubleDQN, DQNConfig
from hrgl_bench.agents.networks import ObsSpec

FORMAT = "hrgl_bench.double_dqn"
FORMAT_VERSION = 1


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
    numpy_state = np.random.get_state(legacy=False)
    numpy_state["state"]["key"] = torch.from_numpy(numpy_state["state"]["key"].astype(np.int64))
    return {"python": random.getstate(), "numpy": numpy_state, "torch": torch.get_rng_state()}


def _restore_global_rng(state: dict[str, Any]) -> None:
    numpy_state = dict(state["numpy"])
    numpy_state["state"] = dict(numpy_state["state"])
    numpy_state["state"]["key"] = numpy_state["state"]["key"].numpy().astype(np.uint32)
    np.random.set_state(numpy_state)
    random.setstate(state["python"])
    torch.set_rng_state(state["torch"])


def _atomic_save(payload: dict[str, Any], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            torch.save(payload, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp_name, 0o644)  # mkstemp creates 0600; checkpoints are ordinary result files
        os.replace(tmp_name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise
    # Persist the rename itself; without this a power cut can forget the new directory entry.
    with contextlib.suppress(OSError):
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def save_checkpoint(
    path: str | os.PathLike[str],
    agent: DoubleDQN,
    *,
    include_replay: bool = False,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Writes ``agent`` to ``path`` atomically and returns the path.

    ``include_replay`` is needed for a bit-exact resume of training (it can be hundreds of MB).
    ``extra`` is caller state stored alongside (runner counters, env seeds); keep it to tensors and
    plain python values so it loads with ``weights_only=True``.
    """
    target = Path(path)
    payload = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "obs_spec": agent.spec.to_dict(),
        "num_actions": agent.num_actions,
        "config": agent.config.to_dict(),
        "agent": agent.state_dict(),
        "replay": agent.replay.state_dict() if include_replay else None,
        "global_rng": _global_rng_state(),
        "extra": dict(extra or {}),
    }
    _atomic_save(payload, target)
    return target


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The raw payload (CPU tensors), after checking it is a checkpoint of this format."""
    source = Path(path)
    payload = torch.load(source, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{source} is not a {FORMAT} checkpoint")
    if payload.get("version") != FORMAT_VERSION:
        raise ValueError(f"{source} has checkpoint version {payload.get('version')}, expected {FORMAT_VERSION}")
    return payload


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


def load_agent(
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
