"""Benchmark suites: one TOML file each in ``suites/``, loaded, validated and expanded into jobs.

A suite file states only what is its own; the settings the suites share live in ``suites/_shared.toml``,
merged under every suite beside it (its header gives the precedence). The tables and where each documents
its keys (one convention: an attribute docstring under each dataclass field):

* ``[suite]``: :class:`SuiteHeader`; ``[generalisation]``: :class:`GeneralisationSpec` (instead of a map);
* ``[env]``: the task, :class:`~hrgl_bench.envs.config.TaskConfig`'s fields over the map's preset, plus
  ``subgoal_horizon`` (k, :class:`~hrgl_bench.agents.hierarchy.agent.HierarchyConfig`'s);
* ``[learner]``: :class:`~hrgl_bench.agents.dqn.learner.DQNConfig` settings shared by every learner (the flat
  agent and both hierarchy levels);
* ``[hierarchy]``: :class:`~hrgl_bench.agents.hierarchy.agent.HierarchyConfig` settings shared by the
  hierarchical methods (hrl, achmp, hrgl);
* ``[methods.<name>]``: :class:`MethodEntry`;
* ``[profiles.<name>]``: :class:`~hrgl_bench.runner.profiles.ProfileBudget`, one per profile;
* ``[ablation]``, ``[paper]``: :class:`AblationSpec`, :class:`PaperReference`.

Every error names the file, the line and the dotted key (:class:`SuiteError`).
"""

from __future__ import annotations

import dataclasses
import os
import re
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from hrgl_bench.agents import external
from hrgl_bench.agents.dqn.learner import DQNConfig
from hrgl_bench.agents.external import ExternalMethodError, canonical_target, is_target, method_spec
from hrgl_bench.agents.factory import method_config
from hrgl_bench.agents.hierarchy.config import HierarchyConfig
from hrgl_bench.agents.registry import BASELINE_HIERARCHY, HIERARCHICAL, LABELS, UnknownMethodError
from hrgl_bench.envs.config import TaskConfig, task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.experiment.budget import TrainConfig
from hrgl_bench.runner.profiles import PROFILES, TRAIN_FIELDS, ProfileBudget
from hrgl_bench.runner.suite_types import (
    PAPER_METRICS,
    AblationSpec,
    GeneralisationSpec,
    MethodEntry,
    PaperFigure,
    PaperReference,
    Suite,
    SuiteError,
    SuiteHeader,
    UnknownNameError,
    deep_merge,
    resolved_params,
)
from hrgl_bench.runner.tomlkeys import KeyLines, key_parts
from hrgl_bench.typed import ConfigError, dataclass_from_dict, param_value

SUITES_ENV = "HRGL_BENCH_SUITES"
METHOD_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
TOP_LEVEL = ("suite", "env", "learner", "hierarchy", "methods", "profiles", "generalisation", "ablation", "paper")
METHOD_KEYS = ("base", "label", "params")
# The runner owns these: every job gets its own seed, and a method's family is its base.
RUNNER_OWNED = ("seed", "method")
# A [profiles.<name>] table: TrainConfig's fields (but the job's seed) beside ProfileBudget's own.
PROFILE_KEYS = (*TRAIN_FIELDS, *(f.name for f in fields(ProfileBudget) if f.name != "train"))
METHOD_LABELS = LABELS  # the registry's
SHARED_FILE = "_shared.toml"
# The tables that _shared.toml (and each of its [scale.<name>] tables) may set for every suite beside it.
SHARED_TABLES = ("env", "learner", "hierarchy", "profiles")


# --- finding suite files --------------------------------------------------------------------------------------


def suite_dirs() -> list[Path]:
    """Where suite names are looked up: $HRGL_BENCH_SUITES, ./suites, then the checkout's suites/."""
    dirs = []
    if os.environ.get(SUITES_ENV):
        dirs.extend(Path(p) for p in os.environ[SUITES_ENV].split(os.pathsep) if p)
    dirs.append(Path.cwd() / "suites")
    dirs.append(Path(__file__).resolve().parents[2] / "suites")
    unique: list[Path] = []
    for d in dirs:
        if d.is_dir() and d.resolve() not in [u.resolve() for u in unique]:
            unique.append(d)
    return unique


def available_suites(dirs: list[Path] | None = None) -> dict[str, Path]:
    """Suite name -> file; an earlier directory wins. Files whose name starts with ``_`` (``_shared.toml``)
    are not suites."""
    found: dict[str, Path] = {}
    for d in dirs if dirs is not None else suite_dirs():
        for path in sorted(d.glob("*.toml")):
            if not path.name.startswith("_"):
                found.setdefault(path.stem, path)
    return found


def find_suite(name_or_path: str, dirs: list[Path] | None = None) -> Path:
    """A suite's file from its name, or a path to a ``.toml`` file."""
    if name_or_path.endswith(".toml"):
        path = Path(name_or_path)
        if not path.is_file():
            raise UnknownNameError(f"suite file '{name_or_path}' not found")
        return path
    known = available_suites(dirs)
    if name_or_path not in known:
        where = ", ".join(str(d) for d in (dirs if dirs is not None else suite_dirs())) or "no suites directory"
        raise UnknownNameError(f"unknown suite '{name_or_path}' (valid: {', '.join(known) or 'none'}; "
                               f"looked in {where})")
    return known[name_or_path]


def load_suites(names: list[str], dirs: list[Path] | None = None) -> list[Suite]:
    suites = [load_suite(find_suite(n, dirs)) for n in names]
    seen: set[str] = set()
    for s in suites:
        if s.name in seen:
            raise UnknownNameError(f"suite '{s.name}' is named twice")
        seen.add(s.name)
    return suites


def suite_task(suite: str, seed_index: int = 0) -> TaskConfig:
    """The training task of a suite (its name, or a path to its ``.toml``): the map's preset under the suite's
    ``[env]``, exactly what the runner trains its methods on (give it to
    :class:`~hrgl_bench.integrations.sb3.GridCoverageSB3VecEnv` or ``gym.make``'s ``config``). ``seed_index``
    matters only on a generalisation suite, whose i-th seed trains on its i-th training map."""
    if isinstance(seed_index, bool) or not isinstance(seed_index, int) or seed_index < 0:
        raise ValueError(f"seed_index must be an integer >= 0, got {seed_index!r}")
    train_task, _ = load_suites([suite])[0].tasks_for(seed_index)
    return train_task


# --- loading and validating one file ------------------------------------------------------------------------


@dataclass(frozen=True)
class _Layer:
    """One file's tables in the merge; ``data`` sits at ``prefix`` in its file (``scale.large`` for a scale)."""

    path: Path
    data: dict[str, Any]
    keys: KeyLines
    prefix: str = ""

    def depth(self, parts: list[str]) -> int:
        """How many leading parts of a dotted key this layer's tables hold."""
        node: Any = self.data
        for depth, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                return depth
            node = node[part]
        return len(parts)

    def error(self, key: str | None, message: str) -> SuiteError:
        """A SuiteError at ``key`` as this file writes it (with the layer's prefix) and its line."""
        if key is None:
            return SuiteError(self.path, None, None, message)
        written = f"{self.prefix}.{key}" if self.prefix else key
        return SuiteError(self.path, self.keys.line_of(written), written, message)


class _Checker:
    """Turns ConfigError and ValueError into SuiteError naming the file, line and key that set the value.

    ``layers`` are the merged files, lowest first (the suite's own file last)."""

    def __init__(self, layers: list[_Layer]):
        self.layers = layers
        self.path = layers[-1].path

    def layer_of(self, key: str) -> _Layer:
        """The file that wrote ``key``: the one holding most of its dotted path; the suite's own file wins a
        tie, as it wins the merge."""
        parts = key_parts(key)
        return max(reversed(self.layers), key=lambda layer: layer.depth(parts))

    def error(self, key: str | None, message: str) -> SuiteError:
        if key is None:
            return SuiteError(self.path, None, None, message)
        return self.layer_of(key).error(key, message)

    def table(self, data: dict[str, Any], key: str) -> dict[str, Any]:
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table, got {type(value).__name__} {value!r}")
        return value

    def only_keys(self, data: dict[str, Any], allowed: tuple[str, ...], prefix: str) -> None:
        for key in data:
            if key not in allowed:
                where = f"{prefix}.{key}" if prefix else key
                raise self.error(where, f"unknown key (valid keys: {', '.join(allowed)})")

    def build(self, cls, data: dict[str, Any], prefix: str, base=None):
        try:
            return dataclass_from_dict(cls, data, prefix, base=base)
        except ConfigError as exc:
            raise self.from_config_error(exc, prefix, data) from None

    def from_config_error(self, exc: ConfigError, prefix: str, data: dict[str, Any]) -> SuiteError:
        """A SuiteError at the key of ``exc``, refined to a field where a whole-table check names one."""
        message = str(exc).removeprefix(f"{exc.key}: ")
        return self.error(refine_key(exc.key, message, prefix, data), message)


def load_suite(path: Path | str) -> Suite:
    """Read and validate one suite file over the ``_shared.toml`` beside it (if any); raises
    :class:`SuiteError` naming the file, line and key that set a bad value."""
    path = Path(path)
    if path.name == SHARED_FILE:
        raise SuiteError(path, None, None, "holds the settings the suites beside it share; it is not a suite")
    own = _read_layer(path)
    shared_path = path.parent / SHARED_FILE
    layers = [*_shared_layers(_read_layer(shared_path), own), own] if shared_path.is_file() else [own]
    if len(layers) == 1 and isinstance(own.data.get("suite"), dict) and "scale" in own.data["suite"]:
        raise own.error("suite.scale", f"names a scale of {SHARED_FILE}, but there is none beside this suite")
    data: dict[str, Any] = {}
    for layer in layers:
        data = deep_merge(data, layer.data)
    return _parse(_Checker(layers), data)


def _read_layer(path: Path) -> _Layer:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SuiteError(path, None, None, f"cannot read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        match = re.search(r"\(at line (\d+)", str(exc))
        raise SuiteError(path, int(match.group(1)) if match else None, None, f"invalid TOML: {exc}") from None
    return _Layer(path, data, KeyLines(text))


def _shared_layers(shared: _Layer, own: _Layer) -> list[_Layer]:
    """The layers under a suite's own file: ``_shared.toml``'s top-level tables, then the
    ``[scale.<name>]`` that the suite's ``[suite].scale`` names."""
    valid = ", ".join((*SHARED_TABLES, "scale"))
    for key in shared.data:
        if key not in (*SHARED_TABLES, "scale"):
            raise shared.error(key, f"unknown key: not shared by the suites (valid keys: {valid}); set it in "
                                    "each suite's own file")
    scales = shared.data.get("scale", {})
    if not isinstance(scales, dict):
        raise shared.error("scale", f"expected a table of named scales, got {scales!r}")
    for name, table in scales.items():
        if not isinstance(table, dict):
            raise shared.error(f"scale.{name}", f"expected a table, got {table!r}")
        for key in table:
            if key not in SHARED_TABLES:
                raise shared.error(f"scale.{name}.{key}", f"unknown key (valid keys: {', '.join(SHARED_TABLES)})")
    layers = [_Layer(shared.path, {k: v for k, v in shared.data.items() if k != "scale"}, shared.keys)]
    header = own.data.get("suite")
    name = header.get("scale") if isinstance(header, dict) else None
    if name is None:
        return layers
    if not isinstance(name, str) or name not in scales:
        raise own.error("suite.scale", f"not a scale of {shared.path} (scales: {', '.join(scales) or 'none'})")
    return [*layers, _Layer(shared.path, scales[name], shared.keys, prefix=f"scale.{name}")]


def _parse(check: _Checker, data: dict[str, Any]) -> Suite:
    path = check.path
    check.only_keys(data, TOP_LEVEL, "")
    header = check.build(SuiteHeader, check.table(data, "suite"), "suite")
    generalisation = _generalisation(check, data, path)
    if (header.map is None) == (generalisation is None):
        raise check.error("suite.map", "name either a map in [suite] or train/eval maps in [generalisation]")
    if generalisation is None:
        header = dataclasses.replace(header, map=_resolve_map(header.map, path))
        maps = [("suite.map", header.map)]
    else:
        maps = ([(f"generalisation.train_maps[{i}]", m) for i, m in enumerate(generalisation.train_maps)]
                + [(f"generalisation.eval_maps[{i}]", m) for i, m in enumerate(generalisation.eval_maps)])
    task, k = _task(check, data, header, maps)
    learner = _learner(check, data)
    hierarchy = _hierarchy(check, data, "hierarchy", check.table(data, "hierarchy"))
    profiles = _profiles(check, data)
    methods = _methods(check, data, learner, hierarchy, k, profiles)
    ablation = _ablation(check, data, methods)
    paper = _paper(check, data, methods)
    return Suite(name=path.stem, path=path, header=header, task=task, subgoal_horizon=k, learner=learner,
                 hierarchy=hierarchy, methods=methods, profiles=profiles, generalisation=generalisation,
                 ablation=ablation, paper=paper)


def _resolve_map(spec: str, path: Path) -> str:
    """Relative ``.txt`` and ``.png`` maps (and target PNGs) are relative to the suite file; names and
    generated specs stay as they are."""
    if not isinstance(spec, str):
        return spec
    if Path(spec).suffix.lower() in (".txt", ".png") and not Path(spec).is_absolute():
        return str((path.parent / spec).resolve())
    return spec


def _generalisation(check: _Checker, data: dict[str, Any], path: Path) -> GeneralisationSpec | None:
    if "generalisation" not in data:
        return None
    spec = check.build(GeneralisationSpec, check.table(data, "generalisation"), "generalisation")
    return GeneralisationSpec(tuple(_resolve_map(m, path) for m in spec.train_maps),
                              tuple(_resolve_map(m, path) for m in spec.eval_maps))


def _task(check: _Checker, data: dict[str, Any], header: SuiteHeader,
          maps: list[tuple[str, str]]) -> tuple[TaskConfig, int]:
    env = dict(check.table(data, "env"))
    for owned, where in (("map", "[suite].map or [generalisation]"), ("milestones", "[suite].milestone")):
        if owned in env:
            raise check.error(f"env.{owned}", f"set this in {where}")
    k = env.pop("subgoal_horizon", HierarchyConfig.subgoal_horizon)  # the dataclass field's default
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise check.error("env.subgoal_horizon", f"expected an integer >= 1 (k), got {k!r}")
    if "target_map" in env:
        env["target_map"] = _resolve_map(env["target_map"], check.layer_of("env.target_map").path)
    # The map's preset (pooling and battery of a shipped map) under the suite's [env].
    base = task_config_for_map(maps[0][1], milestones=(header.milestone,))
    task = check.build(TaskConfig, env, "env", base=base)
    _check_maps(check, task, maps)
    return task, k


def _check_maps(check: _Checker, task: TaskConfig, maps: list[tuple[str, str]]) -> None:
    """Every map loads and passes validation with this task's sensor; all have one size."""
    shapes: dict[tuple[int, int], str] = {}
    for key, spec in maps:
        try:
            core = GridCore(task.with_overrides(map=spec), 1, seed=0)
        except ValueError as exc:
            raise check.error(key, str(exc)) from None
        shapes.setdefault(core.map.shape, key)
    if len(shapes) > 1:
        sizes = ", ".join(f"{h}x{w} ({key})" for (h, w), key in shapes.items())
        raise check.error(maps[0][0], f"all maps of a suite must have one size (a learned agent's input depends "
                                      f"on it), got {sizes}")


def _no_runner_keys(check: _Checker, table: dict[str, Any], prefix: str) -> None:
    for key in RUNNER_OWNED:
        if key in table:
            raise check.error(f"{prefix}.{key}", "set by the runner for every job; remove it")


def _learner(check: _Checker, data: dict[str, Any]) -> dict[str, Any]:
    learner = check.table(data, "learner")
    _no_runner_keys(check, learner, "learner")
    check.build(DQNConfig, learner, "learner", base=DQNConfig())
    return learner


def _hierarchy(check: _Checker, data: dict[str, Any], prefix: str, table: dict[str, Any]) -> dict[str, Any]:
    if "subgoal_horizon" in table:
        raise check.error(f"{prefix}.subgoal_horizon", "k is set once per suite, in [env].subgoal_horizon")
    _no_runner_keys(check, table, prefix)
    _validate_params(check, BASELINE_HIERARCHY, table, prefix)
    return table


def _validate_params(check: _Checker, base: str, params: dict[str, Any], prefix: str) -> None:
    try:
        method_config(base, params, seed=0, prefix=prefix)
    except ConfigError as exc:
        raise check.from_config_error(exc, prefix, params) from None


def refine_key(key: str, message: str, prefix: str, data: dict[str, Any]) -> str:
    """Checks that span a whole table (``__post_init__``) report the table's key; their messages name the
    field they are about ("invalid DQNConfig: lr must be > 0"), so the first word of the message that is a
    key written in that table becomes the error's key. Best effort: otherwise the table's key (and line)
    stays."""
    node: Any = data
    relative = key[len(prefix):].lstrip(".") if key.startswith(prefix) else None
    if relative is None:
        return key
    for part in (p for p in relative.split(".") if p):
        if not isinstance(node, dict) or part not in node:
            return key
        node = node[part]
    if not isinstance(node, dict):
        return key
    for word in re.finditer(r"[A-Za-z_][A-Za-z0-9_]*", message):
        if word.group(0) in node:
            return f"{key}.{word.group(0)}"
    return key


def _profiles(check: _Checker, data: dict[str, Any]) -> dict[str, ProfileBudget]:
    table = check.table(data, "profiles")
    check.only_keys(table, tuple(PROFILES), "profiles")
    missing = [p for p in PROFILES if p not in table]
    if missing:
        raise check.error("profiles", f"every suite sets a budget for each profile; missing: {', '.join(missing)}")
    budgets = {}
    for name in PROFILES:
        prefix = f"profiles.{name}"
        raw = table[name]
        if not isinstance(raw, dict):
            raise check.error(prefix, f"expected a table, got {raw!r}")
        for sub in ("learner", "hierarchy"):
            if sub in raw and not isinstance(raw[sub], dict):
                raise check.error(f"{prefix}.{sub}", f"expected a table, got {raw[sub]!r}")
        check.only_keys(raw, PROFILE_KEYS, prefix)
        train = check.build(TrainConfig, {k: v for k, v in raw.items() if k in TRAIN_FIELDS}, prefix,
                            base=TrainConfig())
        budget = check.build(ProfileBudget, {k: v for k, v in raw.items() if k not in TRAIN_FIELDS}, prefix,
                             base=ProfileBudget(train=train))
        _no_runner_keys(check, budget.learner, f"{prefix}.learner")
        check.build(DQNConfig, budget.learner, f"{prefix}.learner", base=DQNConfig())
        _hierarchy(check, data, f"{prefix}.hierarchy", budget.hierarchy)
        budgets[name] = budget
    return budgets


def _methods(check: _Checker, data: dict[str, Any], learner: dict[str, Any], hierarchy: dict[str, Any], k: int,
             profiles: dict[str, ProfileBudget]) -> dict[str, MethodEntry]:
    table = check.table(data, "methods")
    if not table:
        raise check.error("methods", "a suite needs at least one [methods.<name>] table")
    methods = {}
    for name, raw in table.items():
        prefix = f"methods.{name}"
        if not METHOD_NAME.match(name):
            raise check.error(prefix, "method names use letters, digits, '-' and '_' only")
        if not isinstance(raw, dict):
            raise check.error(prefix, f"expected a table, got {raw!r}")
        check.only_keys(raw, METHOD_KEYS, prefix)
        base, spec = _method_base(check, raw.get("base", name), f"{prefix}.base" if "base" in raw else prefix)
        default_label = spec.label if base == name or spec.kind == "external" else name
        label = raw.get("label", default_label)
        if not isinstance(label, str):
            raise check.error(f"{prefix}.label", f"expected a string, got {label!r}")
        params = raw.get("params", {})
        if not isinstance(params, dict):
            raise check.error(f"{prefix}.params", f"expected a table, got {params!r}")
        _no_runner_keys(check, params, f"{prefix}.params")
        if base in HIERARCHICAL and "subgoal_horizon" in params:
            raise check.error(f"{prefix}.params.subgoal_horizon",
                              "k is set once per suite, in [env].subgoal_horizon")
        for budget in profiles.values():
            _validate_params(check, base, resolved_params(base, learner, hierarchy, k, budget, params),
                             f"{prefix}.params")
        methods[name] = MethodEntry(name, base, label, params)
    return methods


def _method_base(check: _Checker, base: Any, key: str):
    """A method's base, canonical (an external file's path absolute, relative to the suite file), and its entry
    in the registry (an external class is loaded and checked here, so a bad one fails at its key)."""
    if not isinstance(base, str):
        raise check.error(key, f"expected a method name or FILE.py:CLASS, got {base!r}")
    written = base
    try:
        if is_target(base):
            base = canonical_target(base, check.layer_of(key).path.parent)
        return base, method_spec(base)
    except ExternalMethodError as exc:
        raise check.error(key, f"'{written}': {exc.reason}") from None
    except UnknownMethodError as exc:
        raise check.error(key, str(exc)) from None


def _ablation(check: _Checker, data: dict[str, Any], methods: dict[str, MethodEntry]) -> AblationSpec | None:
    if "ablation" not in data:
        return None
    spec = check.build(AblationSpec, check.table(data, "ablation"), "ablation")
    if spec.parameter is not None:
        for entry in methods.values():
            if param_value(entry.params, spec.parameter) is None:
                raise check.error(f"methods.{entry.name}.params",
                                  f"the ablation sweeps '{spec.parameter}', so every method must set it")
    return spec


def _paper(check: _Checker, data: dict[str, Any], methods: dict[str, MethodEntry]) -> PaperReference | None:
    if "paper" not in data:
        return None
    table = check.table(data, "paper")
    source = table.get("source")
    if not isinstance(source, str) or not source:
        raise check.error("paper.source" if "source" in table else "paper",
                          "name the paper's table or figure these numbers come from, e.g. source = \"Table 1\"")
    figures = {}
    for name, raw in table.items():
        if name == "source":
            continue
        if name not in methods:
            raise check.error(f"paper.{name}", f"not a method of this suite (methods: {', '.join(methods)})")
        if not isinstance(raw, dict):
            raise check.error(f"paper.{name}", f"expected a table of {', '.join(PAPER_METRICS)}, got {raw!r}")
        figures[name] = check.build(PaperFigure, raw, f"paper.{name}")
    return PaperReference(source, figures)


def select_methods(suites: list[Suite], names: list[str] | None) -> dict[str, list[str]]:
    """Per suite, the methods to run: all, or those of ``names`` it has; unknown names list valid ones."""
    if names is None:
        return {s.name: list(s.methods) for s in suites}
    known = {m for s in suites for m in s.methods}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise UnknownNameError(f"unknown method '{unknown[0]}' (valid for {', '.join(s.name for s in suites)}: "
                               f"{', '.join(sorted(known))})")
    chosen = {s.name: [m for m in s.methods if m in names] for s in suites}
    for s in suites:
        if not chosen[s.name]:
            raise UnknownNameError(f"suite '{s.name}' has none of the methods {', '.join(names)} "
                                   f"(it has: {', '.join(s.methods)})")
    return chosen


def with_external_methods(suites: list[Suite], values: list[str] | tuple[str, ...]) -> tuple[list[Suite], list[str]]:
    """The suites with the ``--method [NAME=]TARGET`` methods added to each, and the added methods' names.

    Each class is loaded, checked against the protocol and tried for one step on every suite's task here, in the
    driver, so a broken one fails before any job starts, in one line naming the value (:class:`ValueError`)."""
    added = [(text, external_entry(text)) for text in values]
    names = [entry.name for _, entry in added]
    for name in names:
        if names.count(name) > 1:
            raise ValueError(f"--method: two values are named '{name}'; name one of them as NAME=TARGET")
    out = []
    for suite in suites:
        for text, entry in added:
            if entry.name in suite.methods:
                raise ValueError(f"--method {text}: suite '{suite.name}' already has a method named '{entry.name}'; "
                                 "give yours another name as NAME=TARGET")
            probe_external(text, entry, suite.task)
        out.append(dataclasses.replace(suite, methods={**suite.methods, **{e.name: e for _, e in added}}))
    return out, names


def external_entry(text: str) -> MethodEntry:
    """The suite entry of a ``--method [NAME=]TARGET`` value, its class loaded and checked (ValueError, one line)."""
    try:
        option = external.parse_method_option(text)
        base = external.canonical_target(option.target) if is_target(option.target) else option.target
        spec = method_spec(base)
        if spec.kind != "external":
            raise ValueError(f"--method {text}: '{base}' is a built-in method; choose it with --methods")
        name = option.name or external.suggested_name(base)
    except ExternalMethodError as exc:
        raise ValueError(f"--method {text}: {exc.reason}") from None
    except UnknownMethodError as exc:
        raise ValueError(f"--method {text}: {exc}") from None
    if not METHOD_NAME.match(name):
        raise ValueError(f"--method {text}: method name '{name}' may use letters, digits, '-' and '_' only; give one "
                         "as NAME=TARGET")
    return MethodEntry(name, base, spec.label)


def probe_external(text: str, entry: MethodEntry, task: TaskConfig) -> None:
    """One step of the method on ``task`` (:func:`hrgl_bench.agents.external.probe`), its failure one line."""
    try:
        external.probe(entry.base, external.external_config(entry.base, {}, "params"), task)
    except ExternalMethodError as exc:
        raise ValueError(f"--method {text}: {exc.reason}") from None
    except ConfigError as exc:  # a Config field without a default: --method gives no parameters
        raise ValueError(f"--method {text}: {exc}; a method with required parameters is named in a suite's "
                         "[methods.<name>] with its params") from None
