"""The loaded form of a suite: the dataclasses each table of a suite file becomes (:class:`Suite` and its parts),
the errors that name a suite's file, line and key, and the layering of a method's parameters
(:func:`resolved_params`). :mod:`hrgl_bench.runner.suites` reads the files into these."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrgl_bench.agents.external import method_spec
from hrgl_bench.agents.hierarchy.config import LEVEL_DEFAULTS
from hrgl_bench.agents.registry import DDQN, HIERARCHICAL
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.experiment.job import JobSpec
from hrgl_bench.runner.profiles import ProfileBudget

PAPER_METRICS = ("coverage", "arrival", "steps")


class SuiteError(ValueError):
    """A bad suite file: where (file and line) and which dotted key."""

    def __init__(self, path: Path | str, line: int | None, key: str | None, message: str):
        self.path, self.line, self.key, self.message = str(path), line, key, message
        where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {key}: {message}" if key else f"{where}: {message}")


class UnknownNameError(ValueError):
    """An unknown suite or method name; the message lists the valid ones."""


@dataclass(frozen=True)
class SuiteHeader:
    """The ``[suite]`` table."""

    description: str = ""
    """One line for ``hrgl-bench list`` and the report."""
    map: str | None = None
    """A shipped map name, a ``.txt`` map (relative to the suite file) or a ``generated:HxW:seed=S`` spec."""
    milestone: float = 0.65
    """Coverage rate whose arrival rate and steps-to-arrive the tables report."""
    seeds: tuple[int, ...] = (0, 1, 2)
    """The seeds every method runs (distinct, >= 0); a profile's or ``--seeds``' count continues the list."""
    figures: str = ""
    """Which of the paper's tables and figures this suite reproduces."""
    scale: str | None = None
    """A ``[scale.<name>]`` of ``_shared.toml`` whose settings lie over the shared ones (``"large"``: the
    budgets of the 50x50 and larger maps); None: the shared settings alone."""

    def __post_init__(self) -> None:
        if not 0.0 < self.milestone <= 1.0:
            raise ValueError(f"milestone must lie in (0, 1], got {self.milestone}")
        if not self.seeds:
            raise ValueError("seeds must name at least one seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct, got {list(self.seeds)}")
        if any(s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be >= 0, got {list(self.seeds)}")


@dataclass(frozen=True)
class GeneralisationSpec:
    """The ``[generalisation]`` table: train on some maps, evaluate on unseen ones. All maps have one size,
    because a learned agent's input layout depends on the map size."""

    train_maps: tuple[str, ...]
    """Job ``i`` (the i-th seed) trains on ``train_maps[i % len]`` (its learning curve too)."""
    eval_maps: tuple[str, ...]
    """Job ``i``'s final evaluation runs on ``eval_maps[i % len]``; none of them is a training map."""

    def __post_init__(self) -> None:
        if not self.train_maps or not self.eval_maps:
            raise ValueError("train_maps and eval_maps must each name at least one map")
        shared = sorted(set(self.train_maps) & set(self.eval_maps))
        if shared:
            raise ValueError(f"evaluation maps must be unseen in training, but {shared} are in both")


@dataclass(frozen=True)
class AblationSpec:
    """The ``[ablation]`` table: its plot compares the methods' final coverage (paper Figs 10, 11)."""

    figure: str
    """The paper figure it reproduces, e.g. 'Fig. 10'."""
    title: str = ""
    """The plot's title."""
    parameter: str | None = None
    """Dotted method parameter swept (e.g. 'lambda_adj'); the plot puts its value on the x axis."""


@dataclass(frozen=True)
class PaperFigure:
    """A ``[paper].<method>`` table: one method's numbers as the paper reports them; absent ones are None."""

    coverage: float | None = None
    """Final coverage rate."""
    arrival: float | None = None
    """Arrival rate at the milestone."""
    steps: float | None = None
    """Mean steps to the milestone."""


@dataclass(frozen=True)
class PaperReference:
    """The ``[paper]`` table: the published numbers the report sets beside the suite's."""

    source: str
    """The paper's table or figure they come from, e.g. 'Table 1'."""
    figures: dict[str, PaperFigure]
    """Method name -> its numbers (every other key of the table)."""


@dataclass(frozen=True)
class MethodEntry:
    """A ``[methods.<name>]`` table: one method (or ablation variant) of the suite."""

    name: str
    """The table's ``<name>``: letters, digits, '-' and '_'."""
    base: str
    """The method family it instantiates (default: the name): a built-in one, or a class from outside the package
    (``FILE.py:Class``, relative to the suite file; ``module:Class``; an entry point's name: see
    :mod:`hrgl_bench.agents.external`)."""
    label: str
    """Its name in tables and plots (default: the family's label, or the name of a variant)."""
    params: dict[str, Any] = field(default_factory=dict)
    """What makes this method or variant what it is, over the shared settings (nothing else)."""

    @property
    def role(self) -> str:
        """'method' for the hierarchical methods, 'external' for a class from outside the package, 'reference' for
        the other rows beside them."""
        if self.base in HIERARCHICAL:
            return "method"
        return "external" if method_spec(self.base).kind == "external" else "reference"


@dataclass(frozen=True)
class Suite:
    """A loaded suite: its file's tables over the shared ones, validated."""

    name: str
    """The file's stem."""
    path: Path
    header: SuiteHeader
    task: TaskConfig
    """The training task: the map's preset under ``[env]``, with the suite's milestone."""
    subgoal_horizon: int
    """k: the hierarchy's subgoal horizon and its adjacency horizon."""
    learner: dict[str, Any]
    hierarchy: dict[str, Any]
    methods: dict[str, MethodEntry]
    profiles: dict[str, ProfileBudget]
    generalisation: GeneralisationSpec | None = None
    ablation: AblationSpec | None = None
    paper: PaperReference | None = None

    @property
    def milestone(self) -> float:
        return self.header.milestone

    @property
    def max_steps(self) -> int:
        """What an episode that never reaches the milestone counts as."""
        return self.task.max_episode_steps

    def seeds(self, count: int | None = None) -> tuple[int, ...]:
        """The suite's first ``count`` seeds, continued past its list with the next integers."""
        listed = self.header.seeds
        if count is None:
            return listed
        if count < 1:
            raise ValueError(f"--seeds must be >= 1, got {count}")
        extra = range(max(listed) + 1, max(listed) + 1 + max(0, count - len(listed)))
        return (*listed, *extra)[:count]

    def tasks_for(self, index: int) -> tuple[TaskConfig, TaskConfig | None]:
        """Training task and (generalisation suites) evaluation task of the ``index``-th seed."""
        if self.generalisation is None:
            return self.task, None
        train_maps, eval_maps = self.generalisation.train_maps, self.generalisation.eval_maps
        return (self.task.with_overrides(map=train_maps[index % len(train_maps)]),
                self.task.with_overrides(map=eval_maps[index % len(eval_maps)]))

    def method_params(self, method: str, profile: str) -> dict[str, Any]:
        """The full parameter table of ``method`` under ``profile``: shared settings, then the method's own."""
        entry = self.methods[method]
        budget = self.profiles[profile]
        return resolved_params(entry.base, self.learner, self.hierarchy, self.subgoal_horizon, budget, entry.params)

    def jobs(self, profile: str, methods: list[str] | None = None, seeds: int | None = None) -> list[JobSpec]:
        budget = self.profiles[profile]
        chosen = list(self.methods) if methods is None else methods
        specs = []
        for index, seed in enumerate(self.seeds(seeds if seeds is not None else budget.seeds)):
            train_task, eval_task = self.tasks_for(index)
            for name in chosen:
                entry = self.methods[name]
                specs.append(JobSpec(suite=self.name, method=name, base=entry.base, seed=seed, task=train_task,
                                     params=self.method_params(name, profile), train=budget.train,
                                     final_episodes=budget.final_episodes, eval_task=eval_task))
        return specs

    def metadata(self) -> dict[str, Any]:
        """What a report needs to know about the suite, written beside its jobs (``suite.json``)."""
        return {
            "name": self.name, "source": str(self.path), "description": self.header.description,
            "figures": self.header.figures, "map": self.header.map, "milestone": self.milestone,
            "max_steps": self.max_steps, "seeds": list(self.header.seeds),
            "generalisation": None if self.generalisation is None else {
                "train_maps": list(self.generalisation.train_maps),
                "eval_maps": list(self.generalisation.eval_maps)},
            # The colour too: a report or comparison made later, in a process that never loaded an external
            # method, draws it in the colour of the run.
            "methods": [{"name": m.name, "base": m.base, "label": m.label, "role": m.role, "params": m.params,
                         "colour": method_spec(m.base).colour} for m in self.methods.values()],
            "ablation": None if self.ablation is None else {
                "figure": self.ablation.figure, "title": self.ablation.title,
                "parameter": self.ablation.parameter},
            "paper": None if self.paper is None else {
                "source": self.paper.source,
                "figures": {k: {m: getattr(v, m) for m in PAPER_METRICS} for k, v in self.paper.figures.items()}},
        }


def deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """``extra`` over ``base``, merging nested tables key by key."""
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def resolved_params(base: str, learner: dict[str, Any], hierarchy: dict[str, Any], k: int,
                    budget: ProfileBudget, own: dict[str, Any]) -> dict[str, Any]:
    """Layering: shared learner, each level's own defaults (:data:`LEVEL_DEFAULTS`), shared hierarchy (with k),
    profile overrides, then the method's own. A level's own default (the low level's learning rate) sits
    above the shared ``[learner]`` table; a suite changes it in ``[hierarchy.high]`` / ``[hierarchy.low]``."""
    if base not in DDQN:  # the references, sb3 (its own SB3Config) and external methods take their own params only
        return copy.deepcopy(own)
    shared_learner = deep_merge(learner, budget.learner)
    if base not in HIERARCHICAL:  # the flat DDQN: one learner, no levels
        return deep_merge(shared_learner, own)
    own_defaults = {name: {key: list(v) if isinstance(v, tuple) else v for key, v in LEVEL_DEFAULTS[name].items()}
                    for name in ("high", "low")}
    # A profile's learner overrides (budgets) still reach every level.
    levels = {name: deep_merge(deep_merge(learner, own_defaults[name]), budget.learner) for name in ("high", "low")}
    # k is both the subgoal horizon and the adjacency horizon, as in HRAC.
    layered = {**levels, "subgoal_horizon": k, "adjacency": {"k_steps": k}}
    layered = deep_merge(layered, hierarchy)
    layered = deep_merge(layered, budget.hierarchy)
    return deep_merge(layered, own)
