"""What a hierarchical job's low level does on the options it flies: greedy episodes from a finished job's
checkpoint, each option's distance band, whether it arrived, and the cell path of the first misses.

    .venv/bin/python scripts/probe_low_level.py runs/<run>/<suite>/<method>/seed<S> [--envs 16] [--misses 8]

The diagnostics table gives the same arrival rates per band over a job's final episodes; this shows the paths
behind them (on Mahan at `quick`: the learned low level oscillating between two cells short of its subgoal).
"""

from __future__ import annotations

# isort: off
import hrgl_bench  # noqa: F401 -- first: it pins the CPU kernels before numpy and torch choose theirs
# isort: on

import argparse
import collections
import json
from pathlib import Path

import numpy as np
import torch

from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.experiment.job import load_agent, task_from_dict

BANDS = ((1, 5), (6, 10), (11, 20), (21, 10**9))


def band_of(distance: int) -> str:
    return next(f"{lo}-{hi}" if hi < 10**9 else f"{lo}+" for lo, hi in BANDS if lo <= distance <= hi)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("job", type=Path, help="a finished hierarchical job's directory (with checkpoint.pt)")
    parser.add_argument("--envs", type=int, default=16, help="greedy episodes, one per env")
    parser.add_argument("--misses", type=int, default=8, help="missed options to print, nearest bands first")
    parser.add_argument("--seed", type=int, default=123, help="the episodes' seed")
    args = parser.parse_args()
    torch.set_num_threads(1)
    task = task_from_dict(json.loads((args.job / "config.json").read_text())["job"]["task"])
    agent = load_agent(args.job / "checkpoint.pt", task)[0]
    core = GridCore(task, args.envs, seed=args.seed)
    obs = core.reset()
    agent.begin_episodes(core, np.arange(args.envs))
    ctx = agent.option_state(core)
    width = core.map.shape[1]
    counts: collections.Counter = collections.Counter()
    misses: list[tuple[int, int, list[int]]] = []
    flying: dict[int, tuple[int, int, list[int]]] = {}  # env -> (distance, subgoal, path)
    while not core.done.all():
        live = ~core.done
        actions = agent.act(obs, core, explore=False)
        begun = live & (ctx.acted == 1) | ctx.returning  # a decision this step ends the env's previous option
        for env in np.flatnonzero(begun):
            if env in flying:
                distance, subgoal, path = flying.pop(env)
                arrived = path[-1] == subgoal
                counts[(band_of(distance), arrived)] += 1
                if not arrived:
                    misses.append((distance, subgoal, path))
            if not ctx.returning[env]:
                flying[env] = (int(ctx.decision_distance[env]), int(ctx.subgoal[env]), [int(core.pos[env])])
        core.step(actions, active=live)
        obs = core.observe()
        for env, (_, _, path) in flying.items():
            path.append(int(core.pos[env]))
    for lo, hi in BANDS:
        band = f"{lo}-{hi}" if hi < 10**9 else f"{lo}+"
        hit, miss = counts[(band, True)], counts[(band, False)]
        if hit + miss:
            print(f"subgoals {band:>6} steps away: {hit + miss:4d} options, arrived {hit / (hit + miss):6.1%}")
    for distance, subgoal, path in sorted(misses, key=lambda m: m[0])[:args.misses]:
        cells = " ".join(f"{divmod(c, width)}" for c in path).replace(" ", "")
        print(f"missed: {distance} steps to {divmod(subgoal, width)}, flew {cells}")


if __name__ == "__main__":
    main()
