"""The env and training speed of this checkout against another commit's, measured alternately in one run.

    git worktree add --detach ../hrgl-old 837cf5f     # the commit to compare against
    .venv/bin/python scripts/compare_speed.py ../hrgl-old --rounds 6 --what single,batched,flat

These machines are shared and noisy, so a speed claim about a change is a ratio taken in one run: each round
measures every side once, each measurement in a fresh process (its own imports, its own torch threads), the
sides in turn, and the table gives each side's median and the median of the per-round ratios. ``--what``:

* ``single``: random-action steps/s of ``gym.make("hrgl_bench/GridCoverage-Urban-v0")``, beside MiniGrid's
  ``MiniGrid-Empty-16x16-v0`` in the same process (the ``bench`` extra);
* ``batched``: the batched Urban core at N = 1024, env-steps/s;
* ``flat`` (or any method name): ``bench train``'s training loop for that method on Urban, env-steps/s.

Both checkouts run in this venv (``PYTHONPATH`` points at each). ``--kernels native`` (the default) compares the
code alone; the portable pin's own cost is ``--sides other:native,this:native,this:portable``. Commits before the
``bench`` package (837cf5f and older) keep the benchmarks in ``hrgl_bench/bench.py``; both layouts are read.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

THIS = Path(__file__).resolve().parents[1]

PROBE = r"""
import json, sys
what, seconds, steps = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
import hrgl_bench  # first: the kernel pin, where the checkout has one
try:
    from hrgl_bench.bench.env import batched_rate, minigrid_rate, single_env_rate
    from hrgl_bench.bench.train import training_rates
except ImportError:  # the layout before the bench package
    from hrgl_bench.bench import batched_rate, minigrid_rate, single_env_rate, training_rates
if what == "single":
    out = {"urban single env": single_env_rate("urban", seconds), "MiniGrid-Empty-16x16": minigrid_rate(seconds)}
elif what == "batched":
    out = {"urban N=1024": batched_rate("urban", 1024, seconds)}
else:
    rate = training_rates((what,), "urban", env_steps=steps, eval_every=steps // 2, floor_seconds=1.0)[0]
    out = {f"train {what}": rate.env_steps_per_s}
print(json.dumps(out))
"""


def measure(checkout: Path, kernels: str, what: str, seconds: float, steps: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(checkout), HRGL_BENCH_CPU_KERNELS=kernels)
    done = subprocess.run([sys.executable, "-c", PROBE, what, str(seconds), str(steps)], env=env,
                          capture_output=True, text=True, cwd=checkout)
    if done.returncode:
        last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"compare_speed: {checkout} ({kernels}) failed on {what!r}: {last}")
    return {k: v for k, v in json.loads(done.stdout.strip().splitlines()[-1]).items() if v is not None}


def parse_sides(text: str, other: Path) -> list[tuple[str, Path, str]]:
    sides = []
    for item in text.split(","):
        name, _, kernels = item.partition(":")
        if name not in ("this", "other") or kernels not in ("native", "portable"):
            raise SystemExit(f"compare_speed: --sides item {item!r}: expected this|other:native|portable")
        sides.append((f"{name}:{kernels}", THIS if name == "this" else other, kernels))
    return sides


def table_row(key: str, rates: dict[tuple[str, str], list[float]], labels: list[str]) -> str:
    """One measure's medians per side and the median of its per-round ratios to the first side."""
    base = rates.get((key, labels[0]), [])
    cells = [f"{statistics.median(rates[(key, label)]):,.0f}" if (key, label) in rates else "" for label in labels]
    ratios = [f"{statistics.median([a / b for a, b in zip(rates[(key, label)], base, strict=True)]):.2f}"
              for label in labels[1:] if (key, label) in rates and base]
    return f"| {key} | {' | '.join(cells)} | {', '.join(ratios)} |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("other", type=Path, help="the checkout to compare against (e.g. a git worktree)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--what", default="single,batched,flat", help="single, batched and/or method names")
    parser.add_argument("--sides", default="other:native,this:native")
    parser.add_argument("--seconds", type=float, default=4.0, help="per env measurement")
    parser.add_argument("--train-steps", type=int, default=6000, help="env steps per training measurement")
    args = parser.parse_args(argv)
    if not (args.other / "hrgl_bench" / "__init__.py").is_file():
        raise SystemExit(f"compare_speed: {args.other} is not an hrgl-bench checkout (no hrgl_bench/__init__.py)")
    sides = parse_sides(args.sides, args.other.resolve())
    rates: dict[tuple[str, str], list[float]] = {}
    for round_ in range(args.rounds):
        for what in args.what.split(","):
            for label, checkout, kernels in sides:
                for key, value in measure(checkout, kernels, what, args.seconds, args.train_steps).items():
                    rates.setdefault((key, label), []).append(value)
                    print(f"round {round_}: {key:24s} {label:16s} {value:12,.0f}", flush=True)
    print(f"\n| measure | {' | '.join(label for label, _, _ in sides)} | median ratio to {sides[0][0]} |")
    print(f"|---|{'---:|' * len(sides)}---|")
    for key in dict.fromkeys(k for k, _ in rates):
        print(table_row(key, rates, [label for label, _, _ in sides]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
