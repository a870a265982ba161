"""What ``hrgl-bench demo`` does (its arguments: :mod:`hrgl_bench.cli.demo`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.cli.args import map_task
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.grid.render import render_map_rgb, save_png
from hrgl_bench.experiment.evaluate import run_episodes


def demo_command(args: argparse.Namespace) -> int:
    policy = make_reference_policy(args.policy, seed=args.seed)
    config = map_task(args, args.map)
    core = GridCore(config, 1, seed=args.seed)
    log = run_episodes(policy, core, 1, record_trajectories=True)
    record = log.records[0]
    print(f"map {core.map.name} {core.map.shape[0]}x{core.map.shape[1]}, policy {args.policy}, seed {args.seed}")
    print(f"coverage {record['coverage']:.1%}  landed {bool(record['landed'])}  steps {int(record['steps'])}  "
          f"battery left {int(record['battery'])}  safety activations {int(record['safety_activations'])}")
    for key in (k for k in record if k.startswith("steps_to_")):
        step = int(record[key])
        print(f"{key.replace('steps_to_', 'steps to ')}: {step if step >= 0 else 'not reached'}")
    out = Path(args.out if args.out is not None else f"demo-output/{core.map.name}.png")
    image = render_map_rgb(core.map, uncovered=core.coverage.uncovered_map(0), position=core.cell_of(0),
                           trajectory=log.trajectories[0], footprint_half_size=config.sensor_half_size,
                           title=f"{core.map.name}: {args.policy}, coverage {record['coverage']:.1%}", legend=True)
    save_png(image, out)
    print(f"wrote {out}")
    return 0
