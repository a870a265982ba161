"""The package's layering, read from its source: every import (at the top of a module or inside a function) goes
from a higher layer to a lower one, no two modules import each other through any chain, and no module or function
outgrows what a reader can hold (issue 16's goals). A new upward import or circle fails here with its file and
line, before it turns into an ImportError that depends on which module happens to be imported first."""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

from hrgl_bench.extras import EXTRAS

PACKAGE = Path(__file__).resolve().parents[1] / "hrgl_bench"

LAYERS = (
    ("cpu_kernels", "numba_cache", "typed", "seeding", "exit_codes", "gl", "storage", "assets", "extras"),
    ("machine",),  # the pin's check and the machine record: numpy, over the pin
    ("compute", "checkpoint"),  # torch's set-up, over the kernel pin; the one agent format, over torch
    ("maps",),
    ("envs",),
    ("hrgl_bench",),      # the package itself: it pins the kernels and registers the envs
    ("integrations",),    # adapters over the envs for other libraries (SB3); the sb3 agent builds on them
    ("agents",),
    ("rollout",),
    ("experiment", "media"),
    ("analysis",),
    ("runner",),
    ("transfer", "bench"),
    ("cli",),
)
"""Lowest first: a unit (a top-level module or subpackage of hrgl_bench) imports only units of lower layers, and
modules of its own unit."""
LAYER_OF = {unit: index for index, units in enumerate(LAYERS) for unit in units}

MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 60


@dataclass(frozen=True)
class Import:
    source: str
    target: str
    line: int

    @property
    def where(self) -> str:
        return f"{self.source.replace('.', '/')}.py:{self.line}"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _known(name: str) -> str | None:
    """The package module a dotted name lives in (``a.b.C`` -> ``a.b``), or None outside the package."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _targets(module: str, node: ast.Import | ast.ImportFrom) -> list[str]:
    if isinstance(node, ast.Import):
        names = [alias.name for alias in node.names]
    else:
        base = node.module or ""
        if node.level:
            package = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
            for _ in range(node.level - 1):
                package = package.rpartition(".")[0]
            base = f"{package}.{base}" if base else package
        names = [f"{base}.{alias.name}" for alias in node.names]
    return [t for t in (_known(n) for n in names if n.split(".")[0] == "hrgl_bench") if t and t != module]


def _imports() -> list[Import]:
    found = []
    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                found += [Import(module, target, node.lineno) for target in _targets(module, node)]
    return found


IMPORTS = _imports()


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def test_every_unit_has_a_layer():
    assert sorted({_unit(m) for m in MODULES} - set(LAYER_OF)) == []


def test_no_import_goes_up_or_sideways():
    bad = [f"{i.where}: {i.source} imports {i.target} ({_unit(i.target)} is not below {_unit(i.source)})"
           for i in IMPORTS if _unit(i.source) != _unit(i.target)
           and LAYER_OF[_unit(i.target)] >= LAYER_OF[_unit(i.source)]]
    assert bad == []


def _circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles = []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    circles.append(sorted(component))
    return circles


def test_no_import_circles_even_through_imports_inside_functions():
    edges: dict[str, set[str]] = {m: set() for m in MODULES}
    for i in IMPORTS:
        edges[i.source].add(i.target)
    assert _circles(edges) == []


def test_the_circle_finder_finds_a_circle():
    # The check above must be able to fail: a -> b -> c -> a is one circle, d hangs off it.
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_and_functions_stay_readable(module):
    source = MODULES[module].read_text(encoding="utf-8")
    assert len(source.splitlines()) <= MAX_MODULE_LINES, f"{module}: split it by concern"
    long = [f"{node.name} ({node.end_lineno - node.lineno + 1} lines, line {node.lineno})"
            for node in ast.walk(ast.parse(source)) if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert long == []


IMPORTS_ALLOWED_IN_FUNCTIONS = {
    "minigrid": "the bench extra; importing it registers MiniGrid's ids, wanted only when `bench env` measures it",
    "imageio_ffmpeg": "the video extra, wanted only when an MP4 is written or read",
    "OpenGL": "PyOpenGL binds to the GL platform of the context current at its import, so it follows the context",
}
"""The only imports inside functions: everything else is imported at a module's top, and modules that need an
extra are loaded through hrgl_bench.extras.load_extra."""


def _function_imports() -> list[tuple[str, str]]:
    found = []
    for module, path in MODULES.items():
        for fn in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, ast.Import):
                        found += [(f"{module}:{node.lineno}", a.name.split(".")[0]) for a in node.names]
                    elif isinstance(node, ast.ImportFrom):
                        found.append((f"{module}:{node.lineno}", "." * node.level + (node.module or "").split(".")[0]))
    return found


def test_imports_inside_functions_are_only_of_optional_libraries():
    found = _function_imports()
    assert [(where, name) for where, name in found if name not in IMPORTS_ALLOWED_IN_FUNCTIONS] == []
    assert len(found) == len(IMPORTS_ALLOWED_IN_FUNCTIONS)  # one place each


def test_every_module_loaded_for_an_extra_exists():
    calls = [node for path in MODULES.values() for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
             if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "load_extra"]
    assert len(calls) >= 2  # the sb3 agent and the Ray executor
    for call in calls:
        extra, target = (arg.value for arg in call.args)
        module, _, attribute = target.partition(":")
        assert extra in EXTRAS and module in MODULES, target
        assert f"def {attribute}" in MODULES[module].read_text() or f"class {attribute}" in MODULES[module].read_text()

