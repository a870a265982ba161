"""The numba cache is keyed by every compiled module's source, so no cached caller outlives an edit to a callee."""

import ast
import os
import shutil

from hrgl_bench import numba_cache
from hrgl_bench.numba_cache import COMPILED_MODULES, PACKAGE, sources_digest


def test_the_key_covers_every_compiled_module():
    # A compiled module left out of the key would let a cached caller (fly_ticks, controller_thrusts) run its old
    # code after an edit to it.
    compiled = sorted(path.relative_to(PACKAGE).as_posix() for path in PACKAGE.rglob("*.py") if _compiles(path))
    assert sorted(COMPILED_MODULES) == compiled


def _compiles(path) -> bool:
    """Whether a module has a function decorated with numba's ``njit``, ``jit`` or ``intrinsic`` (bare, called or
    dotted): code that compiles into its callers."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.FunctionDef):
            for decorator in node.decorator_list:
                target = decorator.func if isinstance(decorator, ast.Call) else decorator
                name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
                if name in ("njit", "jit", "intrinsic"):
                    return True
    return False


def test_an_edit_to_any_compiled_module_moves_the_cache(tmp_path, monkeypatch):
    for name in COMPILED_MODULES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(PACKAGE / name, tmp_path / name)
    monkeypatch.setattr(numba_cache, "PACKAGE", tmp_path)
    assert numba_cache.sources_digest() == sources_digest()
    seen = {sources_digest()}
    for name in COMPILED_MODULES:
        path = tmp_path / name
        path.write_text(path.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
        seen.add(numba_cache.sources_digest())
    assert len(seen) == len(COMPILED_MODULES) + 1


def test_importing_the_package_points_numba_at_it_unless_the_user_did(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    numba_cache.use_source_keyed_cache()
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "hrgl-bench" / f"numba-{sources_digest()}")
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/elsewhere")
    numba_cache.use_source_keyed_cache()
    assert os.environ["NUMBA_CACHE_DIR"] == "/elsewhere"
