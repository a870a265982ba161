"""Where numba caches the package's compiled functions: a directory keyed by the sources of every compiled module.

numba invalidates a cached function when *its own* file changes, but a compiled function carries the code of the
compiled functions it calls, which may live in other files: after an edit to ``avoidance.py`` the cached
``controller_thrusts`` (``controller.py``) and ``fly_ticks`` (``flight.py``) would go on running the old filter,
silently. So the cache lives in a directory named by a hash of all the compiled modules' sources
(:data:`COMPILED_MODULES`, which a test keeps equal to the modules with ``njit``, ``jit`` or ``intrinsic``
code): any edit to any of them
starts a fresh cache, and a checkout never runs code it does not hold. A ``NUMBA_CACHE_DIR`` the user set is left
alone. Set when ``hrgl_bench`` is imported, before numba is (numba reads the variable once).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

COMPILED_MODULES = (
    "envs/quadrotor/avoidance.py",
    "envs/quadrotor/controller.py",
    "envs/quadrotor/flight.py",
    "envs/quadrotor/native.py",
    "maps/uavsim_rays.py",
)
"""The package's modules with numba-compiled functions, relative to the package."""

PACKAGE = Path(__file__).resolve().parent


def sources_digest() -> str:
    """A short hash of the compiled modules' sources, in :data:`COMPILED_MODULES`' order."""
    digest = hashlib.sha256()
    for name in COMPILED_MODULES:
        digest.update(name.encode())
        digest.update((PACKAGE / name).read_bytes())
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    """The cache directory of these sources: under ``$XDG_CACHE_HOME`` (default ``~/.cache``)."""
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return root / "hrgl-bench" / f"numba-{sources_digest()}"


def use_source_keyed_cache() -> None:
    """Point ``NUMBA_CACHE_DIR`` at :func:`cache_dir` unless it is set already."""
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = str(cache_dir())
