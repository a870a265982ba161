"""A goal-reaching low level, pretrained once per map and suite run and shared by every hierarchical method.

The low level of HRL, ACHMP and HRGL is the same goal-conditioned DDQN; only the high levels differ. Learning
to reach subgoals from scratch in every job spends most of a small budget on navigation and leaves the high
level choosing among subgoals its low level cannot reach yet. With ``HierarchyConfig.pretrain_low_steps > 0``
a job starts its low level from weights trained for that many env steps on uniformly random reachable
subgoals with hindsight relabelling (an HRL agent whose high level only explores). The weights are a
function of the task and the low level's settings alone, so every method and seed of a suite run shares one
copy, cached under the run directory (``<out>/<suite>/pretrained/low-<key>.pt``) and made by whichever job
gets there first (a file lock keeps parallel workers from training it twice). Tables state it.
"""

from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hrgl_bench.checkpoint import read_checkpoint, write_checkpoint
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.storage import CheckpointError

PRETRAIN_SEED = 0
"""The pretraining's own seed: one shared low level per suite run, whatever the jobs' seeds."""
PRETRAIN_ENVS = 8
"""Envs the pretraining steps in lockstep."""
PRETRAINED_KIND = "pretrained_low_level"
"""The checkpoint kind of the cached weights (:mod:`hrgl_bench.storage`)."""

_MEMORY: dict[str, dict[str, Any]] = {}  # key -> weights, for jobs that run without a run directory


def pretrain_key(task: TaskConfig, config) -> str:
    """A digest of everything the pretrained weights depend on."""
    low = dataclasses.asdict(config.low)
    low.pop("seed", None)
    data = {"task": dataclasses.asdict(task), "low": low, "k": config.subgoal_horizon,
            "arrival_bonus": config.arrival_bonus, "hindsight": config.hindsight,
            "scripted_return": config.scripted_return, "steps": config.pretrain_low_steps,
            "num_envs": PRETRAIN_ENVS, "seed": PRETRAIN_SEED}
    if config.option_limit != "k":  # added later: the default leaves the keys of earlier runs as they were
        data["option_limit"] = config.option_limit
    if config.random_subgoal_reach:
        data["random_subgoal_reach"] = True
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


Pretrain = Callable[[TaskConfig, Any], dict[str, Any]]
"""``pretrain(task, config) -> weights``: the training run itself, passed in because it drives the step loop
(:func:`hrgl_bench.experiment.train.pretrain_low_level`), which sits above the agents."""


def pretrained_low_level(task: TaskConfig, config, cache_dir: Path | None,
                         pretrain: Pretrain) -> tuple[dict[str, Any], str]:
    """The shared pretrained weights for ``(task, config)``: loaded from ``cache_dir`` when another job made
    them, else trained now by ``pretrain`` (and saved there). Returns the weights and the cache key."""
    key = pretrain_key(task, config)
    if cache_dir is None:
        if key not in _MEMORY:
            _MEMORY[key] = pretrain(task, config)
        return _MEMORY[key], key
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    path = cache_dir / f"low-{key}.pt"
    with open(cache_dir / f"low-{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one job trains, the others wait and then load its file
        try:
            if path.is_file():
                try:
                    return read_checkpoint(path, PRETRAINED_KIND), key
                except CheckpointError:  # a torn or foreign file is rebuilt, never trusted
                    path.unlink()
            weights = pretrain(task, config)
            write_checkpoint(path, PRETRAINED_KIND, weights)  # the project's checkpoint format and atomic writer
            return weights, key
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
