"""``hrgl-bench bench map``: how long a big map takes to load, validate and become a batched core, and the
peak memory of doing it, measured in a fresh process so that nothing else counts.

The map is a plain city written in the text format: 6x6 blocks of buildings of varied heights on a 9-cell
grid of streets, low buildings in every seventh block, a no-fly strip, a landing pad and street targets.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.task_map import load_task_map
from hrgl_bench.maps.gridmap import cell_of

# The child process: its imports (this module's, and through it the package's) are timed apart from the rest.
_CHILD = ("import json, sys, time; start = time.perf_counter(); from hrgl_bench.bench.map import measure; "
          "print(json.dumps(measure(sys.argv[1], int(sys.argv[2]), time.perf_counter() - start)))")


def city_text(size: int) -> str:
    """A ``size`` x ``size`` city map in the text format (see the module docstring)."""
    grid = np.full((size, size), ".", dtype="<U1")
    rows, cols = cell_of(np.arange(size * size), size)
    rows, cols = rows.reshape(size, size), cols.reshape(size, size)
    in_block = (rows % 9 >= 3) & (cols % 9 >= 3)
    block = (rows // 9) * (size // 9 + 1) + cols // 9
    heights = np.array(list("123456789"))[block % 9]
    grid[in_block] = heights[in_block]
    grid[in_block & (block % 7 == 0)] = "b"
    grid[(rows % 9 == 1) & (cols % 4 == 0)] = "T"
    nfz = (rows >= size // 2) & (rows < size // 2 + 2) & (cols > size // 3) & (cols < size // 3 + 20) & ~in_block
    grid[nfz] = "N"
    grid[0:2, 0:2] = "L"
    return f"name: city{size}\n---\n" + "\n".join("".join(row) for row in grid) + "\n"


def measure(path: str, num_envs: int, import_s: float) -> dict:
    """In the child: load and validate the map at ``path``, build ``num_envs`` envs and step them once."""
    imported = time.perf_counter()
    config = TaskConfig(map=path)
    gmap = load_task_map(config, num_envs)
    loaded = time.perf_counter()
    core = GridCore(config, num_envs, seed=0, gmap=gmap)
    core.reset()
    core.step(np.zeros(num_envs, dtype=np.int64))
    built = time.perf_counter()
    return {"import_s": import_s, "load_validate_s": loaded - imported, "build_s": built - loaded,
            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "shape": list(gmap.shape), "num_envs": num_envs}


def run_map_benchmark(size: int, num_envs: int) -> dict:
    """Write the city map, then load it and build ``num_envs`` envs in a child process; its figures."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"city{size}.txt"
        path.write_text(city_text(size), encoding="utf-8")
        child = subprocess.run([sys.executable, "-c", _CHILD, str(path), str(num_envs)],
                               capture_output=True, text=True, check=False)
    if child.returncode != 0:
        raise RuntimeError(child.stderr.strip().splitlines()[-1] if child.stderr.strip() else "child failed")
    return json.loads(child.stdout.strip().splitlines()[-1])


def format_map_benchmark(r: dict) -> str:
    total = r["load_validate_s"] + r["build_s"]
    return (f"map {r['shape'][0]}x{r['shape'][1]}, {r['num_envs']} envs: load + validate {r['load_validate_s']:.2f} s, "
            f"build core {r['build_s']:.2f} s, total {total:.2f} s (imports {r['import_s']:.2f} s not counted); "
            f"peak memory {r['peak_rss_mib']:.0f} MiB (whole process)")
