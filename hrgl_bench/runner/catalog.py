"""``hrgl-bench list`` and ``hrgl-bench eval``: what can be run, and a saved agent on a suite's task."""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

from hrgl_bench.agents.registry import DESCRIPTIONS, METHOD_BASES
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.task import milestone_key
from hrgl_bench.experiment.evaluate import arrival_key, run_episodes, summarise
from hrgl_bench.experiment.job import load_agent
from hrgl_bench.runner.profiles import PROFILES
from hrgl_bench.runner.suites import Suite, SuiteError, available_suites, load_suite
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
    budgets = ", ".join(f"{p} {b.train.total_env_steps}" for p, b in suite.profiles.items())
    return [f"  {name:<18} {suite.header.description}",
            f"  {'':<18} map {Path(where).name if where.endswith('.txt') else where}; milestone "
            f"{suite.milestone:.0%}; seeds {list(suite.header.seeds)}; {suite.header.figures}",
            f"  {'':<18} methods: {', '.join(suite.methods)}",
            f"  {'':<18} env steps per learned job: {budgets}"]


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
    print("\nProfiles (--profile):", file=stream)
    for info in PROFILES.values():
        print(f"  {info.name:<8} {info.length}: {info.purpose}", file=stream)
    return 0


def _eval_tasks(suite: Suite):
    if suite.generalisation is None:
        return [suite.task]
    return [suite.task.with_overrides(map=m) for m in suite.generalisation.eval_maps]


def evaluate_checkpoint(checkpoint: Path, suite: Suite, episodes: int, seed: int, stream: TextIO,
                        json_out: Path | None = None) -> dict:
    """Play ``episodes`` greedy episodes of the saved agent on each of the suite's evaluation tasks."""
    results = {}
    for task in _eval_tasks(suite):
        agent, payload = load_agent(checkpoint, task)
        core = GridCore(task, min(10, episodes), seed=seed)
        log = run_episodes(agent, core, episodes)
        metrics = summarise(log, task.milestones, task.max_episode_steps)
        results[task.map] = metrics
        m = suite.milestone
        print(f"{payload['method']} (seed {payload['seed']}) on {task.map}, {episodes} episodes: coverage "
              f"{metrics['coverage']:.1%}, landed {metrics['landed']:.0%}, cral {metrics['cral']:.1%}, arrival at "
              f"{m:.0%} {metrics[arrival_key(m)]:.0%}, steps to {m:.0%} {metrics[milestone_key(m)]:.1f} "
              f"(misses count as {task.max_episode_steps})", file=stream)
    if json_out is not None:
        atomic_write_json(json_out, results)
    return results
