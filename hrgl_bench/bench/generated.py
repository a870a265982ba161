"""``hrgl-bench bench generated``: how long a generated city map takes to make, to become a batched core and to
run for some steps, in all (the issue's goal: 512x512 with 64 envs in at most 10 s, generation included).

Each repeat runs in a fresh process, so that nothing one builds is cached for the next. The reference is
:mod:`.map`'s text city of the same size, read from a file and measured the same way, alternating with the
generated map so that a neighbour's load on the shared machine falls on both alike: the ratio says what making
the map costs over reading one.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hrgl_bench.bench.map import city_text
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.task_map import load_task_map

_CHILD = ("import json, sys; from hrgl_bench.bench.generated import measure; "
          "print(json.dumps(measure(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))))")
MIN_SIZE = 8
"""The smallest side measured: the reference text city needs a street and a target row beside its pad."""
PARTS = ("make_s", "build_s", "step_s")
"""The phases of one measurement: make (generate or read) and validate the map, build the core, step it."""


def random_valid_steps(core: GridCore, steps: int, seed: int = 0) -> None:
    """``steps`` batched steps of uniformly random allowed actions, full observations and next-step autoreset."""
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        if core.done.any():
            core.reset(np.flatnonzero(core.done), observe=False)
        allowed = core.action_masks()
        # A random score per allowed action, -1 for the others: the argmax is a uniform allowed action.
        core.step(np.where(allowed, rng.random(allowed.shape), -1.0).argmax(axis=1))
        core.observe()


def measure(map_name: str, num_envs: int, steps: int) -> dict:
    """In the child: the seconds of each of :data:`PARTS` for ``map_name`` with ``num_envs`` envs."""
    config = TaskConfig(map=map_name)
    start = time.perf_counter()
    gmap = load_task_map(config, num_envs)
    made = time.perf_counter()
    core = GridCore(config, num_envs, seed=0, gmap=gmap)
    core.reset()
    built = time.perf_counter()
    random_valid_steps(core, steps)
    stepped = time.perf_counter()
    return {"make_s": made - start, "build_s": built - made, "step_s": stepped - built, "shape": list(gmap.shape)}


def _in_child(map_name: str, num_envs: int, steps: int) -> dict:
    child = subprocess.run([sys.executable, "-c", _CHILD, map_name, str(num_envs), str(steps)],
                           capture_output=True, text=True, check=False)
    if child.returncode != 0:
        lines = child.stderr.strip().splitlines()
        raise RuntimeError(lines[-1] if lines else f"{map_name}: the measuring process failed")
    result = json.loads(child.stdout.strip().splitlines()[-1])
    result["total_s"] = sum(result[part] for part in PARTS)
    return result


def run_generated_benchmark(size: int, seed: int, num_envs: int, steps: int, repeats: int) -> dict:
    """``repeats`` measurements each of ``generated:SIZExSIZE:seed=SEED`` and of the text city of that size."""
    if size < MIN_SIZE:
        raise ValueError(f"the map size must be at least {MIN_SIZE} (the reference text city's), got {size}")
    spec = f"generated:{size}x{size}:seed={seed}"
    runs: dict[str, list[dict]] = {spec: [], "text": []}
    with tempfile.TemporaryDirectory() as tmp:
        text = Path(tmp) / f"city{size}.txt"
        text.write_text(city_text(size), encoding="utf-8")
        for name in (spec, str(text)):
            # Untimed: a size the generator refuses or a core that would not fit fails here, in one line.
            load_task_map(TaskConfig(map=name), num_envs)
        for _ in range(repeats):
            runs[spec].append(_in_child(spec, num_envs, steps))
            runs["text"].append(_in_child(str(text), num_envs, steps))
    runs[f"text city {size}x{size} (reference)"] = runs.pop("text")
    return {"num_envs": num_envs, "steps": steps, "repeats": repeats, "runs": runs}


def _row(name: str, runs: list[dict]) -> tuple[str, float]:
    totals = [r["total_s"] for r in runs]
    median = statistics.median(totals)
    parts = " | ".join(f"{statistics.median(r[part] for r in runs):.2f}" for part in PARTS)
    return f"| {name} | {parts} | {min(totals):.2f} | {median:.2f} | {max(totals):.2f} |", median


def format_generated_benchmark(result: dict) -> str:
    """A table of the median seconds of each phase and the best, median and worst total, then the ratio."""
    n, steps = result["num_envs"], result["steps"]
    lines = [f"{n} envs, {steps} random valid steps with observations; seconds, {result['repeats']} fresh processes "
             "each (imports not counted)",
             f"| map | make + validate (median) | build core (median) | {steps} steps (median) | total best | "
             "total median | total worst |", "|---|---:|---:|---:|---:|---:|---:|"]
    medians = []
    for name, runs in result["runs"].items():
        line, median = _row(name, runs)
        lines.append(line)
        medians.append(median)
    lines.append(f"generated / reference (median totals): {medians[0] / medians[1]:.2f}x")
    return "\n".join(lines)
