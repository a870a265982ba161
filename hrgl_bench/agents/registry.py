"""The method registry: the one table that names every method with its facts.

Everything that names a method reads it here: the suite loader (labels, which families exist), the
catalogue (descriptions), the plots (colours), the command line (the learned methods), the job (which
methods learn, which are hierarchical) and the hierarchy itself (what each of its variants adds).
:mod:`hrgl_bench.agents.factory` turns an entry into a config and an agent: the config class and builder
follow from the entry's ``kind``, and a reference is the policy of that name
(:func:`hrgl_bench.agents.planners.make_reference_policy`).

Adding a method: its module, and one entry below. This module is plain data and imports nothing from the
package, so anything may read it cheaply (the command line builds its parser from it) and the hierarchy's
config can read its own variants here (model: BenchMARL's algorithm registry, where one entry names the
algorithm and its capabilities).

A method written outside the package (a researcher's own class) is an *external* entry of this same table,
kept in :data:`EXTERNAL` beside the built-in :data:`METHODS`: ``external.method_spec`` finds either. Its ``base``
names where the class lives, ``"path/to/file.py:Class"``, ``"package.module:Class"`` or the name of a
``hrgl_bench.methods`` entry point, so every process that meets the name (a worker, a resumed run) can load
it again; :mod:`hrgl_bench.agents.external` loads, checks and registers it, and documents what the class must
implement.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Kind = Literal["hierarchical", "learned", "sb3", "reference", "external"]
"""'hierarchical': a variant of :class:`~hrgl_bench.agents.hierarchy.agent.HierarchicalAgent` (HierarchyConfig);
'learned': the flat Double DQN (DQNConfig); 'sb3': sb3-contrib's MaskablePPO, trained in SB3's own loop
(:mod:`hrgl_bench.agents.sb3`, SB3Config); 'reference': a policy that needs no training (no config);
'external': a class from outside the package (:mod:`hrgl_bench.agents.external`), learning or not."""


@dataclass(frozen=True)
class MethodSpec:
    """One method's facts."""

    name: str
    """The method family's name: a suite's ``base``, the job's and the checkpoint's ``base``."""
    label: str
    """Its row label in tables and legends (a suite may give its own)."""
    description: str
    """One line for ``hrgl-bench list``."""
    colour: str
    """Its matplotlib colour in every figure (the paper's Fig. 9, where HRGL is blue)."""
    kind: Kind
    adjacency: bool = False
    """Hierarchical: trains the adjacency network psi and adds its loss (ACHMP's addition)."""
    landmarks: bool = False
    """Hierarchical: coverage and target landmarks and the landmark loss (HRGL's addition)."""
    target: str | None = None
    """External: where the class lives, ``"path/to/file.py:Class"`` (an absolute path) or ``"module:Class"``."""
    trains: bool = False
    """External: the class learns (it has ``observe`` and ``update``), so its jobs train it before scoring it."""
    ceiling: bool = False
    """Reference: a classical planner; the best of them in a table is marked as the reference ceiling."""

    @property
    def learns(self) -> bool:
        return self.kind in ("hierarchical", "learned", "sb3") or self.trains


METHODS: dict[str, MethodSpec] = {m.name: m for m in (
    MethodSpec("hrl", "HRL", "hierarchical DDQN baseline: a high level picks subgoals every k steps, a low level "
               "reaches them", "tab:green", "hierarchical"),
    MethodSpec("achmp", "ACHMP", "HRL plus the adjacency network and its loss, keeping subgoals k-step reachable "
               "(paper stage one)", "tab:orange", "hierarchical", adjacency=True),
    MethodSpec("hrgl", "HRGL", "ACHMP plus coverage and target landmarks that guide the high level globally "
               "(paper stage two)", "tab:blue", "hierarchical", adjacency=True, landmarks=True),
    MethodSpec("flat", "Flat DDQN", "a single Double DQN over primitive actions (reference)", "tab:purple",
               "learned"),
    MethodSpec("sb3", "MaskablePPO (SB3)", "sb3-contrib's MaskablePPO through the SB3 adapter, one configuration "
               "for every suite (reference; the sb3 extra)", "teal", "sb3"),
    MethodSpec("greedy", "Greedy frontier", "classical planner: fly to the cell that sees the most uncovered targets "
               "per step of travel, land before the battery runs out (reference)", "tab:brown", "reference",
               ceiling=True),
    MethodSpec("boustrophedon", "Boustrophedon", "classical lawnmower sweep with a return to land (reference)",
               "tab:gray", "reference", ceiling=True),
    MethodSpec("random", "Random", "uniformly random actions (floor reference)", "tab:olive", "reference"),
)}

METHOD_BASES: tuple[str, ...] = tuple(METHODS)
HIERARCHICAL: tuple[str, ...] = tuple(n for n, m in METHODS.items() if m.kind == "hierarchical")
BASELINE_HIERARCHY: str = next(n for n in HIERARCHICAL if not (METHODS[n].adjacency or METHODS[n].landmarks))
"""The hierarchy with neither addition (HRL): the shared low level pretrains as it, and a suite's shared
``[hierarchy]`` table is checked as its config."""
LEARNED: tuple[str, ...] = tuple(n for n, m in METHODS.items() if m.learns)
DDQN: tuple[str, ...] = tuple(n for n, m in METHODS.items() if m.kind in ("hierarchical", "learned"))
"""The methods built on the benchmark's Double DQN: the suites' ``[learner]`` table configures them (not sb3)."""
REFERENCE_POLICIES: tuple[str, ...] = tuple(n for n, m in METHODS.items() if m.kind == "reference")
CEILINGS: tuple[str, ...] = tuple(n for n, m in METHODS.items() if m.ceiling)
"""The classical planners, whose best row in a table is the reference ceiling."""
LABELS: dict[str, str] = {n: m.label for n, m in METHODS.items()}
COLOURS: dict[str, str] = {n: m.colour for n, m in METHODS.items()}
DESCRIPTIONS: dict[str, str] = {n: m.description for n, m in METHODS.items()}


EXTERNAL: dict[str, MethodSpec] = {}
"""The external methods this process has loaded, by ``base`` (:func:`register_method` adds them)."""


class UnknownMethodError(ValueError):
    """A method name that is neither built in nor loadable; the message says why and lists the built-in ones."""


def register_method(spec: MethodSpec) -> MethodSpec:
    """Add an external method to the registry (again: a no-op). A built-in name cannot be taken."""
    if spec.name in METHODS:
        raise UnknownMethodError(f"'{spec.name}' is a built-in method; an external method needs another name")
    if spec.kind != "external" or not spec.target:
        raise ValueError(f"register_method takes external methods with a target, got {spec}")
    EXTERNAL[spec.name] = spec
    return spec


def registered_spec(base: str) -> MethodSpec | None:
    """The entry of ``base`` if it is built in or already loaded in this process; never imports anything (a
    checkpoint's ``base`` goes through here, and a data file must not decide which code runs)."""
    return METHODS.get(base) or EXTERNAL.get(base)
