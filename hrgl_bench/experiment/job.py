"""One benchmark job: train (if the method learns) and evaluate one method on one task with one seed.

A job is a pure function of its :class:`JobSpec`; the runner decides where and when jobs run, and writes
what :func:`run_job` returns. Checkpoints of learned agents hold every level's weights, optimiser state
and counters, with the task's observation layout, so a checkpoint for another map size or layout fails to
load with a message naming what differs.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from hrgl_bench.agents.external import method_spec
from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.agents.hierarchy.pretrain import pretrained_low_level
from hrgl_bench.agents.registry import HIERARCHICAL, registered_spec
from hrgl_bench.checkpoint import read_checkpoint, write_checkpoint
from hrgl_bench.compute import resolve_device
from hrgl_bench.envs.config import RewardConfig, TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.task import milestone_key
from hrgl_bench.experiment.budget import FINAL_EPISODES, TrainConfig
from hrgl_bench.experiment.evaluate import read_diagnostics, run_episodes, summarise
from hrgl_bench.experiment.train import CurvePoint, PretrainProgress, pretrain_low_level, train, train_sb3
from hrgl_bench.seeding import stream
from hrgl_bench.storage import CheckpointError, verify_checkpoint

CHECKPOINT_KIND = "agent"


@dataclass(frozen=True)
class JobSpec:
    suite: str
    method: str
    """The method's name in the suite (e.g. 'hrgl-no-target')."""
    base: str
    """The method family it instantiates (hrl, achmp, hrgl, flat, greedy, boustrophedon, random, or an external
    class: :mod:`hrgl_bench.agents.external`)."""
    seed: int
    task: TaskConfig
    params: dict[str, Any] = field(default_factory=dict)
    train: TrainConfig = field(default_factory=TrainConfig)
    final_episodes: int = FINAL_EPISODES
    eval_task: TaskConfig | None = None
    """Task of the final evaluation when it differs from training (generalisation suites)."""

    @property
    def job_id(self) -> str:
        return f"{self.suite}/{self.method}/seed{self.seed}"


@dataclass
class JobOutcome:
    final: dict[str, float]
    curve: list[CurvePoint]
    wall_time: float
    env_steps: int
    gradient_updates: int
    trajectory: list[tuple[int, int]]
    episodes: list[dict[str, Any]] = field(default_factory=list)
    """Every final-evaluation episode (see :func:`episode_rows`), so anyone can recompute a table."""
    pretrained: dict[str, Any] | None = None
    """The shared pretrained low level this job started from (cache key, its env steps and updates)."""
    diagnostics: dict[str, float] = field(default_factory=dict)
    """What the method's mechanisms did in the final episodes (:mod:`hrgl_bench.agents.hierarchy.diagnostics`)."""


def run_job(spec: JobSpec, checkpoint_path: Path | None = None,
            on_point=None, device: str = "cpu", on_pretrain: PretrainProgress | None = None) -> JobOutcome:
    """Train and evaluate; writes the checkpoint (learned methods) to ``checkpoint_path`` if given.
    ``device`` is the learners' torch device (``auto``, ``cpu`` or ``cuda``). ``on_point`` hears of each learning-
    curve point; ``on_pretrain`` of the shared low level's pretraining, (0, steps) first (while this job loads the
    low level, or waits for the job that trains it) and then as it trains here."""
    torch.manual_seed(spec.seed)
    config = method_config(spec.base, spec.params, spec.seed, prefix=f"methods.{spec.method}")
    agent = build_agent(spec.base, config, spec.task, spec.seed, device=resolve_device(device))
    start = time.perf_counter()
    pretrained = _start_from_pretrained(agent, spec, config, checkpoint_path, on_pretrain)
    curve: list[CurvePoint] = []
    env_steps = updates = 0
    method = method_spec(spec.base)
    if method.learns:
        trainer = train_sb3 if method.kind == "sb3" else train  # SB3's own loop; every other learner the shared one
        result = trainer(agent, spec.task, dataclasses.replace(spec.train, seed=spec.seed), on_point=on_point)
        curve, env_steps, updates = result.curve, result.env_steps, result.gradient_updates
        if checkpoint_path is not None:
            save_agent(checkpoint_path, agent, spec)
    eval_task = spec.eval_task or spec.task
    # The final episodes depend on the seed alone: paired across methods, disjoint across seeds.
    core = GridCore(eval_task, min(10, spec.final_episodes), seed=stream(spec.seed, "final-eval"))
    log = run_episodes(agent, core, spec.final_episodes, record_trajectories=True)
    final = summarise(log, eval_task.milestones, eval_task.max_episode_steps)
    diagnostics = read_diagnostics(agent, core)
    if not curve:
        # Classical references do not learn: their curve is flat at their final performance.
        curve = [CurvePoint(0, 0.0, final), CurvePoint(spec.train.total_env_steps, 0.0, final)]
    return JobOutcome(final, curve, time.perf_counter() - start, env_steps, updates, log.trajectories[0],
                      episode_rows(log.records, spec.seed, eval_task.milestones), pretrained,
                      diagnostics)


def episode_rows(records: list[dict[str, float]], seed: int,
                 milestones: tuple[float, ...]) -> list[dict[str, Any]]:
    """The final episodes as the rows of a job's ``episodes.csv`` (one ``steps_to_<m>`` column per milestone, -1
    where it was not reached), ordered by env and then by each env's episode order, so that row i of two
    methods of one seed is the same episode start (env i's stream is the seed's, whatever the method)."""
    rows = []
    ordered = sorted(range(len(records)), key=lambda i: (int(records[i]["env"]), i))
    for index, record in enumerate(records[i] for i in ordered):
        out: dict[str, Any] = {"seed": seed, "episode": index, "env": int(record["env"]),
                               "start_row": int(record["start_row"]), "start_col": int(record["start_col"]),
                               "start_battery": int(record["start_battery"]),
                               "coverage": record["coverage"], "landed": bool(record["landed"]),
                               "crashed": bool(record["crashed"]), "steps": int(record["steps"]),
                               "battery": record["battery"], "safety_activations": int(record["safety_activations"]),
                               "return": record["return"]}
        for m in milestones:
            out[milestone_key(m)] = int(record[milestone_key(m)])
        rows.append(out)
    return rows


def starts_from_pretrained(spec: JobSpec, config) -> bool:
    """Whether a job (with its method's ``config``) starts from the suite run's shared pretrained low level."""
    return spec.base in HIERARCHICAL and config.pretrain_low_steps > 0 and config.low_level != "planned"


def pretrained_dir(job_dir: Path) -> Path:
    """Where the shared low level of a job's suite run is cached: ``<out>/<suite>/<method>/seed<S>`` ->
    ``<out>/<suite>/pretrained/``."""
    return Path(job_dir).parents[1] / "pretrained"


def _start_from_pretrained(agent, spec: JobSpec, config, checkpoint_path: Path | None,
                           on_pretrain: PretrainProgress | None = None) -> dict[str, Any] | None:
    """Load the suite run's shared pretrained low level into a hierarchical agent that asks for one."""
    if not starts_from_pretrained(spec, config):
        return None
    cache = None if checkpoint_path is None else pretrained_dir(Path(checkpoint_path).parent)
    if on_pretrain is not None:
        on_pretrain(0, config.pretrain_low_steps)
    weights, key = pretrained_low_level(spec.task, config, cache,
                                        functools.partial(pretrain_low_level, on_progress=on_pretrain))
    agent.low.load_weights(weights)
    return {"key": key, "env_steps": int(weights["env_steps"]), "updates": int(weights["updates"])}


def _layout(task: TaskConfig) -> dict[str, Any]:
    core = GridCore(task, 1, seed=0)
    space = core.observation_shape.space()
    return {"map": core.map.name, "map_shape": list(core.map.shape), "num_actions": core.num_actions,
            "observation": {k: [list(s.shape), str(s.dtype)] for k, s in space.spaces.items()}}


def save_agent(path: Path, agent, spec: JobSpec) -> Path:
    """Write the agent's checkpoint (hrgl_bench/checkpoint.py's format: tensors and JSON, nothing executable)."""
    payload = {"base": spec.base, "method": spec.method, "params": spec.params, "seed": spec.seed,
               "task": task_to_dict(spec.task), "layout": _layout(spec.task), "state": agent.state_dict()}
    return write_checkpoint(path, CHECKPOINT_KIND, payload)


class CheckpointLayoutError(CheckpointError):
    """A checkpoint made for another map size, observation layout or action set."""


def _checked_payload(path: Path, payload: dict[str, Any]) -> dict[str, Any]:
    """The payload's header fields, type-checked, so a damaged file fails here with its name, not deep inside."""
    expected = {"base": str, "method": str, "params": dict, "seed": int, "layout": dict, "state": dict}
    for key, kind in expected.items():
        if not isinstance(payload.get(key), kind) or isinstance(payload.get(key), bool):
            raise CheckpointError(f"{path}: corrupt checkpoint ({key!r} is missing or not a {kind.__name__})")
    if registered_spec(payload["base"]) is None:  # never imported from here: a data file does not pick the code
        raise CheckpointError(f"{path}: unknown method family {payload['base']!r} (an external method's checkpoint "
                              "loads once --method names its class)")
    layout = payload["layout"]
    if not isinstance(layout.get("observation"), dict) or "map_shape" not in layout or "num_actions" not in layout:
        raise CheckpointError(f"{path}: corrupt checkpoint (layout)")
    return payload


def load_agent(path: Path, task: TaskConfig):
    """The one loader of agent checkpoints: rebuild the agent saved at ``path`` for ``task``.

    Raises :class:`~hrgl_bench.storage.CheckpointError` (one line, naming the file) for a missing, corrupt,
    foreign or older file, and :class:`CheckpointLayoutError` for a checkpoint of another layout."""
    path = Path(path)
    verify_checkpoint(path)
    payload = _checked_payload(path, read_checkpoint(path, CHECKPOINT_KIND))
    saved, wanted = payload["layout"], _layout(task)
    problems = [f"{key}: {saved[key]} in checkpoint, {wanted[key]} for this task"
                for key in ("map_shape", "num_actions") if saved[key] != wanted[key]]
    for key in sorted(set(saved["observation"]) | set(wanted["observation"])):
        a, b = saved["observation"].get(key), wanted["observation"].get(key)
        if a != b:
            problems.append(f"observation '{key}': {a} in checkpoint, {b} for this task")
    if problems:
        raise CheckpointLayoutError(f"{path}: checkpoint does not fit the task: " + "; ".join(problems))
    try:
        config = method_config(payload["base"], payload["params"], payload["seed"])
        agent = build_agent(payload["base"], config, task, payload["seed"])
        agent.load_state_dict(payload["state"])
    except Exception as exc:  # noqa: BLE001 -- a damaged state can fail anywhere inside load_state_dict
        # The layout matched, so a failure here is a damaged or hand-edited state, not a wrong task.
        raise CheckpointError(f"{path}: corrupt checkpoint (agent state: {_one_line(exc)})") from None
    return agent, payload


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


def task_to_dict(task: TaskConfig) -> dict[str, Any]:
    return dataclasses.asdict(task)


def task_from_dict(data: dict[str, Any]) -> TaskConfig:
    values = dict(data)
    values["reward"] = RewardConfig(**values.get("reward", {}))
    for key in ("battery_range", "target_fraction", "milestones"):
        if key in values and values[key] is not None:
            values[key] = tuple(values[key])
    return TaskConfig(**values)
