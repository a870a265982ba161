"""``hrgl-bench list`` and ``hrgl-bench eval``: what can be run, and a saved agent on a suite's task."""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

from hrgl_bench.agents.external import ENTRY_POINT_GROUP, entry_points, method_spec
from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.agents.registry import DESCRIPTIONS, METHOD_BASES
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.task import milestone_key
from hrgl_bench.experiment.evaluate import arrival_key, run_episodes, summarise
from hrgl_bench.experiment.job import load_agent
from hrgl_bench.runner.profiles import PROFILES
from hrgl_bench.runner.suites import (
    Suite,
    SuiteError,
    available_suites,
    external_entry,
    load_suite,
    probe_external,
)
from hrgl_bench.storage import atomic_write_json

METHOD_DESCRIPTIONS = DESCRIPTIONS  # the registry's


def _suite_lines(name: str, path: Path) -> list[str]:
    try:
        suite = load_suite(path)
    except SuiteError as exc:
        return [f"  {name:<18} INVALID: {exc}"]
    gen = suite.generalisation
    where = suite.header.map if gen is None else (f"train {len(gen.train_maps)} / eval {len(gen.eval_maps)} "
                                                  "generated maps")
    # A profile may set its own seed count (standard: 10); the suite's list gives the rest theirs.
    budgets = ", ".join(f"{p} {b.train.total_env_steps} x {b.seeds or len(suite.header.seeds)}"
                        for p, b in suite.profiles.items())
    figures = f"; {suite.header.figures}" if suite.header.figures else ""
    return [f"  {name:<18} {suite.header.description}",
            f"  {'':<18} map {Path(where).name if where.endswith('.txt') else where}; milestone "
            f"{suite.milestone:.0%}; seeds {list(suite.header.seeds)}{figures}",
            f"  {'':<18} methods: {', '.join(suite.methods)}",
            f"  {'':<18} env steps per learned job x seeds: {budgets}"]


def list_everything(stream: TextIO) -> int:
    print("Suites (suites/*.toml):", file=stream)
    suites = available_suites()
    if not suites:
        print("  none found (set HRGL_BENCH_SUITES or run from the checkout)", file=stream)
    for name, path in suites.items():
        print("\n".join(_suite_lines(name, path)), file=stream)
    print("\nMethods (a suite's [methods.<name>] has one of these bases):", file=stream)
    for base in METHOD_BASES:
        print(f"  {base:<14} {METHOD_DESCRIPTIONS.get(base, '')}", file=stream)
    points = entry_points()
    print(f"  {'(your own)':<14} a class outside the package: `run --method FILE.py:CLASS` (or MODULE:CLASS, or an "
          f"entry point of group {ENTRY_POINT_GROUP}; README 'Your own method')", file=stream)
    for name, target in sorted(points.items()):
        print(f"  {name:<14} entry point: {target}", file=stream)
    print("\nProfiles (--profile):", file=stream)
    for info in PROFILES.values():
        print(f"  {info.name:<8} {info.length}: {info.purpose}", file=stream)
    return 0


def _eval_tasks(suite: Suite):
    if suite.generalisation is None:
        return [suite.task]
    return [suite.task.with_overrides(map=m) for m in suite.generalisation.eval_maps]


def _episode_lines(progress: TextIO | None, what: str, episodes: int):
    """A ``run_episodes`` callback printing ``what: k/N episodes`` to ``progress`` each time another tenth is done."""
    if progress is None:
        return None
    step, shown = max(1, episodes // 10), [0]

    def show(finished: int) -> None:
        if finished // step > shown[0] // step or finished == episodes > shown[0]:
            shown[0] = finished
            print(f"hrgl-bench eval: {what}: {finished}/{episodes} episodes", file=progress, flush=True)

    return show


def evaluate_checkpoint(checkpoint: Path | None, suite: Suite, episodes: int, seed: int, stream: TextIO,
                        json_out: Path | None = None, method: str | None = None,
                        progress: TextIO | None = None) -> dict:
    """Play ``episodes`` greedy episodes of the saved agent on each of the suite's evaluation tasks; ``progress``
    (stderr for the command) gets a line at every tenth of them.

    ``method``, a ``--method`` value, names an external class: scored as it is when it does not learn (no
    checkpoint), or the class whose ``checkpoint`` this is (a checkpoint never imports code by itself)."""
    entry = None if method is None else external_entry(method)
    if entry is not None and checkpoint is None and method_spec(entry.base).learns:
        raise ValueError(f"--method {method}: the class learns; give the checkpoint.pt of one of its jobs to score "
                         "what it learned")
    if entry is None and checkpoint is None:
        raise ValueError("give a CHECKPOINT, or --method for a method of your own")
    results = {}
    for task in _eval_tasks(suite):
        if checkpoint is None:
            probe_external(method, entry, task)
            agent, who = build_agent(entry.base, method_config(entry.base, {}, 0), task, seed=0), entry.label
        else:
            agent, payload = load_agent(checkpoint, task)
            if entry is not None and payload["base"] != entry.base:
                raise ValueError(f"{checkpoint}: a checkpoint of {payload['base']} ('{payload['method']}'), not of "
                                 f"--method {method}")
            who = f"{payload['method']} (seed {payload['seed']})"
        core = GridCore(task, min(10, episodes), seed=seed)
        log = run_episodes(agent, core, episodes, on_finished=_episode_lines(progress, f"{who} on {task.map}",
                                                                             episodes))
        metrics = summarise(log, task.milestones, task.max_episode_steps)
        results[task.map] = metrics
        m = suite.milestone
        print(f"{who} on {task.map}, {episodes} episodes: coverage "
              f"{metrics['coverage']:.1%}, landed {metrics['landed']:.0%}, cral {metrics['cral']:.1%}, arrival at "
              f"{m:.0%} {metrics[arrival_key(m)]:.0%}, steps to {m:.0%} {metrics[milestone_key(m)]:.1f} "
              f"(misses count as {task.max_episode_steps})", file=stream)
    if json_out is not None:
        atomic_write_json(json_out, results)
    return results
