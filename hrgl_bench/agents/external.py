"""Your own method on fair ground: a policy class written outside the package, run and scored like ours.

Naming the class
----------------
A method's ``base`` (what a suite's ``[methods.<name>]`` instantiates) may name a class outside the package in
one of three ways, each loaded again by whichever process meets it (a worker, a resumed run):

* ``path/to/file.py:Class``: a file, imported by path; nothing needs installing. On the command line the path
  is relative to the current directory, in a suite file to that file.
* ``package.module:Class``: a module Python can import (installed, or on ``PYTHONPATH``).
* ``NAME``: an entry point of the group :data:`ENTRY_POINT_GROUP` (``hrgl_bench.methods``) that an installed
  package declares, e.g. in its ``pyproject.toml``::

      [project.entry-points."hrgl_bench.methods"]
      mine = "my_package.agent:MyAgent"

``hrgl-bench run --suite urban --method [NAME=]TARGET`` adds such a method to every suite of the run, beside
the suite's own methods (NAME, the row's method name, defaults to the class's ``name`` attribute, else its class
name); ``hrgl-bench eval --method TARGET`` scores one outside a run. :func:`load_external` imports the class,
checks it against the protocol below and adds it to the one method registry
(:func:`hrgl_bench.agents.registry.register_method`): from there it is a method like any other. A job trains it
(if it learns) on the suite's training budget and scores it on the same final episodes as every other method of
that seed (paired: episode ``i`` of a seed starts in the same cell with the same battery for every method), and
the tables summarise it with the same interquartile mean and 95% stratified-bootstrap interval.

The protocol
------------
The class is built once per job as ``Class(context)``, ``context`` a :class:`MethodContext` (the task, the
observation space, the number of actions, the job's seed and torch device, and the method's parameters). Every
method implements (see :class:`hrgl_bench.agents.base.Policy`):

``begin_episodes(state, envs) -> None``
    Called after the envs ``envs`` (an int64 index array) were reset, before their first action.
``act(obs, state, explore=False) -> np.ndarray``
    One action per env: shape ``(N,)``, int64, each in ``[0, num_actions)`` (the order of
    :class:`hrgl_bench.envs.config.Action`: N, E, S, W, HOVER, LAND). ``obs`` is the batched observation
    (:mod:`hrgl_bench.envs.observation`: ``local``, ``global``, ``battery``, ``position``); its arrays are
    overwritten by the next step, so copy what you keep. ``explore`` is True while training, False in every
    evaluation. An env whose evaluation episodes are all played still gets an entry, which is ignored.

``state`` is the batched task (:class:`hrgl_bench.agents.base.GridState`: the grid core, or the MuJoCo task in the
transfer study): ``config`` (the :class:`~hrgl_bench.envs.config.TaskConfig`), ``map`` (the
:class:`~hrgl_bench.maps.gridmap.GridMap`), ``num_envs``, ``num_actions``, ``pos`` (flat cells,
``row * width + col``), ``battery``, ``coverage`` (e.g. ``coverage.uncovered_map(env)``) and
``action_masks()``: ``(N, A)`` bool, the actions the task's ``action_mask`` rule allows now
(:mod:`hrgl_bench.envs.masks`; every shipped suite uses ``"return"``: refused moves and moves after which no
landing cell stays reachable are masked, so a policy that picks only allowed actions always gets home). A
learned agent that reads only ``obs`` and the mask is comparable with ours; a planner may read the full state,
as the classical references do.

A method that learns also implements (see :class:`hrgl_bench.experiment.train.LearningAgent`):

``observe(obs, actions, result, next_obs, state) -> None``
    One lockstep transition of every env: ``obs`` the (copied) observation the actions were chosen on,
    ``result`` a :class:`~hrgl_bench.envs.task.StepResult` (``reward``, ``terminated``, ``truncated``, each
    ``(N,)``), ``next_obs`` the observation after it (a finished env's last one: it restarts after this call),
    ``state`` the task after the step (so ``state.action_masks()`` is the mask of ``next_obs``).
``update() -> dict[str, float] | None``
    Called once after every ``observe``: learn if it is time to.
``env_steps`` and ``gradient_updates``
    Integer properties: transitions seen and updates made (``final.json`` records the updates).
``state_dict() -> dict`` and ``load_state_dict(state) -> None``
    What the job's ``checkpoint.pt`` holds: nested dicts and lists of tensors, numpy arrays, numbers and
    strings (:mod:`hrgl_bench.storage`: a checkpoint never holds code); ``hrgl-bench eval CHECKPOINT --method
    TARGET`` loads it back.

Optional class attributes: ``name`` (the default method name), ``label`` (its row in tables and legends),
``colour`` (a matplotlib colour), and ``Config``: a dataclass whose fields are the method's parameters, which a
suite's ``[methods.<name>.params]`` sets and checks key by key (a method without one takes no parameters);
``context.config`` holds it. ``examples/`` has a scripted and a learned method to copy.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import re
import sys
import tempfile
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrgl_bench.agents.registry import (
    EXTERNAL,
    METHOD_BASES,
    METHODS,
    MethodSpec,
    UnknownMethodError,
    register_method,
    registered_spec,
)
from hrgl_bench.checkpoint import write_checkpoint
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.typed import ConfigError, dataclass_from_dict

ENTRY_POINT_GROUP = "hrgl_bench.methods"
POLICY_METHODS = ("begin_episodes", "act")
LEARNER_METHODS = ("observe", "update", "state_dict", "load_state_dict")
LEARNER_COUNTERS = ("env_steps", "gradient_updates")
METHOD_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
# Colours no built-in method uses (registry.py), handed out in the order external methods are loaded.
EXTERNAL_COLOURS = ("tab:red", "tab:pink", "tab:cyan", "black", "goldenrod", "darkred", "navy", "lime")
PROTOCOL_DOC = "see hrgl_bench/agents/external.py"

_CLASSES: dict[str, type] = {}
"""The class of each loaded external method, by base (a module is imported once per process)."""


class ExternalMethodError(UnknownMethodError):
    """An external method that cannot be loaded or breaks the protocol. ``target`` is the value as given,
    ``reason`` the one-line explanation without it (so that a caller can prefix its own option or key)."""

    def __init__(self, target: str, reason: str):
        self.target, self.reason = target, reason
        super().__init__(f"{target}: {reason}")


@dataclass(frozen=True)
class MethodContext:
    """What an external method's constructor is given: ``Class(context)``."""

    task: TaskConfig
    """The training task (map, battery range, action-mask rule, ...)."""
    observation_space: Any
    """A ``gymnasium.spaces.Dict`` of the batched observation's arrays, without the env axis."""
    num_actions: int
    seed: int
    """The job's seed: seed your own random generators from it, so a job is reproducible."""
    device: str = "cpu"
    """The torch device the run asks learners to use (``cpu`` or ``cuda``)."""
    config: Any = None
    """The method's parameters as its ``Config`` dataclass (None for a class without one)."""


@dataclass(frozen=True)
class MethodOption:
    """A ``--method [NAME=]TARGET`` value."""

    name: str | None
    """The method's name in the suite (its row and job directories); None: the class's own."""
    target: str
    """``FILE.py:Class``, ``module:Class`` or an entry point's name, as the user wrote it."""


# --- naming a class ---------------------------------------------------------------------------------------------


def is_target(text: str) -> bool:
    """Whether ``text`` names a class (``FILE.py:Class``, ``module:Class``) rather than an entry point's name."""
    return ":" in text


def parse_method_option(text: str) -> MethodOption:
    """``[NAME=]TARGET``; raises :class:`ExternalMethodError` for an empty or malformed value."""
    name, sep, target = text.partition("=")
    if not sep:
        name, target = "", text
    if sep and not METHOD_NAME.match(name):
        raise ExternalMethodError(text, f"method name '{name}' may use letters, digits, '-' and '_' only")
    if not target:
        raise ExternalMethodError(text, "expected [NAME=]FILE.py:CLASS, [NAME=]MODULE:CLASS or an entry point's name")
    return MethodOption(name or None, target)


def _split(target: str) -> tuple[str, str]:
    where, _, cls = target.rpartition(":")
    if not where or not cls.isidentifier():
        raise ExternalMethodError(target, "expected FILE.py:CLASS or MODULE:CLASS (a class name after the last ':')")
    return where, cls


def _is_file(where: str) -> bool:
    return where.endswith(".py") or "/" in where or "\\" in where


def canonical_target(target: str, relative_to: Path | None = None) -> str:
    """``target`` with a file's path made absolute (relative to ``relative_to``, else the current directory), so
    that every process, whatever its directory, finds the same file; a module target is left as it is."""
    where, cls = _split(target)
    if not _is_file(where):
        return target
    path = Path(where).expanduser()
    if not path.is_absolute():
        path = (relative_to or Path.cwd()) / path
    return f"{path.resolve()}:{cls}"


def entry_points() -> dict[str, str]:
    """The installed ``hrgl_bench.methods`` entry points: name -> ``module:Class``."""
    return {ep.name: ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


# --- importing and checking a class -----------------------------------------------------------------------------


PACKAGE_DIR = str(Path(__file__).resolve().parents[1])


def _user_frame(exc: BaseException) -> str:
    """Where in the user's code ``exc`` was raised: the innermost frame outside this package and Python's import
    machinery, as `` (file:line)``; empty when there is none (the message then says enough)."""
    for frame in reversed(traceback.extract_tb(exc.__traceback__)):
        if not frame.filename.startswith(("<", PACKAGE_DIR)):
            return f" ({frame.filename}:{frame.lineno})"
    return ""


def _failure(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "no message"
    return f"{type(exc).__name__}: {text}{_user_frame(exc)}"


def _import_file(target: str, where: str) -> Any:
    path = Path(where)
    if not path.is_file():
        raise ExternalMethodError(target, f"no such file {where}" if not path.exists() else f"{where} is not a file")
    # A module name of its own per file: two examples/agent.py of two projects do not collide, and the module is in
    # sys.modules before it runs, as dataclasses and pickling need.
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:10]  # hash() differs per process; this does not
    name = f"hrgl_bench_external.{re.sub(r'[^0-9A-Za-z_]', '_', path.stem)}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ExternalMethodError(target, f"{where} cannot be imported as a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # noqa: BLE001 -- any error in the user's module is theirs to fix: say which, in a line
        del sys.modules[name]
        raise ExternalMethodError(target, f"importing {where} failed: {_failure(exc)}") from None
    return module


def _import_module(target: str, where: str) -> Any:
    try:
        return importlib.import_module(where)
    except ModuleNotFoundError as exc:
        if exc.name and (where == exc.name or where.startswith(exc.name + ".")):
            raise ExternalMethodError(target, f"no module named '{exc.name}' (install it or put it on PYTHONPATH; "
                                              "a file is named as path/to/file.py:Class)") from None
        raise ExternalMethodError(target, f"importing {where} failed: {_failure(exc)}") from None
    except Exception as exc:  # noqa: BLE001 -- as in _import_file
        raise ExternalMethodError(target, f"importing {where} failed: {_failure(exc)}") from None


def load_class(target: str) -> type:
    """The class ``target`` names (``FILE.py:Class`` or ``module:Class``), imported."""
    where, name = _split(target)
    module = _import_file(target, where) if _is_file(where) else _import_module(target, where)
    cls = getattr(module, name, None)
    if cls is None:
        defined = sorted(n for n, v in vars(module).items() if inspect.isclass(v) and v.__module__ == module.__name__)
        raise ExternalMethodError(target, f"{where} has no '{name}' (its classes: {', '.join(defined) or 'none'})")
    if not inspect.isclass(cls):
        raise ExternalMethodError(target, f"'{name}' in {where} is a {type(cls).__name__}, not a class")
    return cls


def check_class(target: str, cls: type) -> bool:
    """Check ``cls`` against the protocol (the module docstring); returns whether it learns."""
    missing = [m for m in POLICY_METHODS if not callable(getattr(cls, m, None))]
    if missing:
        raise ExternalMethodError(target, f"class {cls.__name__} has no {' or '.join(missing)} method: a policy "
                                          f"implements begin_episodes(state, envs) and act(obs, state, explore) "
                                          f"({PROTOCOL_DOC})")
    learner = [m for m in ("observe", "update") if callable(getattr(cls, m, None))]
    if not learner:
        return False
    lacking = [m for m in LEARNER_METHODS if not callable(getattr(cls, m, None))]
    lacking += [c for c in LEARNER_COUNTERS if not hasattr(cls, c)]
    if lacking:
        raise ExternalMethodError(target, f"class {cls.__name__} has {' and '.join(learner)}, so it learns, but no "
                                          f"{', '.join(lacking)}: a learner implements observe, update, env_steps, "
                                          f"gradient_updates, state_dict and load_state_dict ({PROTOCOL_DOC})")
    config = getattr(cls, "Config", None)
    if config is not None and not (inspect.isclass(config) and dataclasses.is_dataclass(config)):
        raise ExternalMethodError(target, f"{cls.__name__}.Config must be a dataclass (its parameters)")
    return True


def _described(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    return doc.strip().splitlines()[0] if doc.strip() else f"external method {cls.__qualname__}"


def load_external(base: str) -> MethodSpec:
    """Load, check and register the external method ``base`` (a target or an entry point's name)."""
    if base in METHODS or base in EXTERNAL:
        return METHODS.get(base) or EXTERNAL[base]
    if is_target(base):
        target = base
    else:
        points = entry_points()
        if base not in points:
            known = f"; entry points of {ENTRY_POINT_GROUP}: {', '.join(sorted(points))}" if points else ""
            raise UnknownMethodError(f"unknown method '{base}' (valid: {', '.join(METHOD_BASES)}{known}; or a class "
                                     "as FILE.py:CLASS or MODULE:CLASS)")
        target = points[base]
    cls = load_class(target)
    trains = check_class(target, cls)
    colour = getattr(cls, "colour", None)
    if not isinstance(colour, str):
        colour = EXTERNAL_COLOURS[len(EXTERNAL) % len(EXTERNAL_COLOURS)]
    label = getattr(cls, "label", None)
    spec = MethodSpec(base, label if isinstance(label, str) and label else cls.__name__, _described(cls), colour,
                      "external", target=target, trains=trains)
    _CLASSES[base] = cls
    return register_method(spec)


def suggested_name(base: str) -> str:
    """The method name of an external method added without one: its class's ``name``, else its class name."""
    cls = class_of(base)
    name = getattr(cls, "name", None)
    return name if isinstance(name, str) and METHOD_NAME.match(name) else cls.__name__


def class_of(base: str) -> type:
    if base not in _CLASSES:
        load_external(base)
    return _CLASSES[base]


# --- parameters and construction --------------------------------------------------------------------------------


def external_config(base: str, params: dict[str, Any], prefix: str) -> Any:
    """The method's ``Config`` built from ``params`` (checked key by key); None for a class without one."""
    config = getattr(class_of(base), "Config", None)
    if config is None:
        if params:
            raise ConfigError(f"{prefix}.{sorted(params)[0]}", "this external method takes no parameters (give its "
                                                              "class a Config dataclass to accept some)")
        return None
    return dataclass_from_dict(config, params, prefix)


def build_external(base: str, config: Any, task: TaskConfig, seed: int, core, device: str = "cpu") -> Any:
    """``Class(MethodContext(...))`` for ``task``, its layout read off ``core``."""
    context = MethodContext(task, core.observation_shape.space(), int(core.num_actions), int(seed), device, config)
    return class_of(base)(context)


def probe(base: str, config: Any, task: TaskConfig) -> None:
    """Build the method and play one step on two envs of ``task`` (and, for a learner, one observe, update and
    state_dict), so that a broken method fails before a run starts, in one line, not in every job."""
    spec = method_spec(base)
    core = GridCore(task, 2, seed=0)
    step = f"{class_of(base).__name__}(context) failed"
    try:
        agent = build_external(base, config, task, seed=0, core=core)
        obs = core.reset()
        step = "begin_episodes failed"
        agent.begin_episodes(core, np.arange(core.num_envs))
        step = "act failed"
        actions = agent.act(obs, core, explore=True)
        step = "act returned no valid batch of actions"
        checked = core.check_actions(actions)
        if not spec.trains:
            return
        before = {k: v.copy() for k, v in obs.items()}
        result = core.step(checked)
        step = "observe failed"
        agent.observe(before, checked, result, core.observe(), core)
        step = "update failed"
        agent.update()
        step = "state_dict cannot be saved in a checkpoint"
        with tempfile.TemporaryDirectory() as tmp:
            write_checkpoint(Path(tmp) / "probe.pt", "probe", {"state": agent.state_dict()})
    except Exception as exc:  # noqa: BLE001 -- the user's code: any failure is reported in one line
        raise ExternalMethodError(spec.target or base, f"{step} on one step of the suite's task: "
                                                       f"{_failure(exc)}") from None


def method_spec(base: str) -> MethodSpec:
    """The entry of ``base``: built in, loaded before, or an external method loaded now (a worker process meets
    the jobs' external bases here first). Raises :class:`UnknownMethodError` with a one-line reason. It lives here,
    not in the registry, so that the registry stays plain data that imports nothing of the package."""
    spec = registered_spec(base)
    return spec if spec is not None else load_external(base)
