"""The ``hrgl-bench`` command line."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

from hrgl_bench import __version__

Handler = Callable[[argparse.Namespace], int]


def _default_gl() -> None:
    # dm_control and MuJoCo's renderer warn about a missing DISPLAY unless told to render headless.
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"


MAP_HELP = ("shipped map name, a .txt map, a uavSim .png map (its targets from --targets or <stem>_target.png "
            "beside it) or generated:HxW:seed=S")


def _pair(text: str, what: str) -> tuple[int, int]:
    try:
        a, b = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} must be two integers 'A,B', got {text!r}") from None
    return a, b


def _add_map_options(parser: argparse.ArgumentParser) -> None:
    """The task options of every command that takes one map (see TaskConfig for their meaning)."""
    parser.add_argument("--targets", default=None, metavar="PNG", help="uavSim target PNG for a .png map")
    parser.add_argument("--random-targets", action="store_true", help="regenerate targets every episode")
    parser.add_argument("--line-of-sight", default=None, choices=["segment", "uavsim"],
                        help="line-of-sight rule (default: segment)")
    parser.add_argument("--sensor-half-size", type=int, default=None, help="camera half-size r (default: 2)")
    parser.add_argument("--start", type=lambda t: _pair(t, "--start"), default=None, metavar="ROW,COL",
                        help="fixed start cell")
    parser.add_argument("--battery", type=lambda t: _pair(t, "--battery"), default=None, metavar="LO,HI",
                        help="battery range in actions (LO,LO for a fixed battery)")


def _map_task(args: argparse.Namespace, map_spec: str):
    """The TaskConfig for ``map_spec`` with the options of :func:`_add_map_options`."""
    from hrgl_bench.envs.config import task_config_for_map

    overrides = {"target_map": args.targets, "random_targets": args.random_targets or None,
                 "line_of_sight": args.line_of_sight, "sensor_half_size": args.sensor_half_size,
                 "start_cell": args.start, "battery_range": args.battery}
    return task_config_for_map(map_spec, **{k: v for k, v in overrides.items() if v is not None})


def _demo(args: argparse.Namespace) -> int:
    from hrgl_bench.agents.registry import make_reference_policy
    from hrgl_bench.envs.grid_core import GridCore
    from hrgl_bench.envs.gridmap import MapError
    from hrgl_bench.envs.render import render_map_rgb, save_png
    from hrgl_bench.evaluation import run_episodes

    try:
        config = _map_task(args, args.map)
        core = GridCore(config, 1, seed=args.seed)
    except (MapError, ValueError) as exc:
        print(f"hrgl-bench demo: {exc}", file=sys.stderr)
        return 1
    policy = make_reference_policy(args.policy, seed=args.seed)
    log = run_episodes(policy, core, 1, record_trajectories=True)
    record = log.records[0]
    print(f"map {core.map.name} {core.map.shape[0]}x{core.map.shape[1]}, policy {args.policy}, seed {args.seed}")
    print(f"coverage {record['coverage']:.1%}  landed {bool(record['landed'])}  steps {int(record['steps'])}  "
          f"battery left {int(record['battery'])}  safety activations {int(record['safety_activations'])}")
    for key in (k for k in record if k.startswith("steps_to_")):
        step = int(record[key])
        print(f"{key.replace('steps_to_', 'steps to ')}: {step if step >= 0 else 'not reached'}")
    out = Path(args.out if args.out is not None else f"demo-output/{core.map.name}.png")
    out.parent.mkdir(parents=True, exist_ok=True)
    image = render_map_rgb(core.map, uncovered=core.coverage.uncovered_map(0), position=core.cell_of(0),
                           trajectory=log.trajectories[0], footprint_half_size=config.sensor_half_size,
                           title=f"{core.map.name}: {args.policy}, coverage {record['coverage']:.1%}")
    save_png(image, out)
    print(f"wrote {out}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from hrgl_bench.bench import format_rates, run_env_benchmark

    if args.target == "render":
        return _bench_render(args)
    if args.target == "mcap":
        return _bench_mcap(args)
    if args.target == "train":
        return _bench_train(args)
    if args.target == "map":
        from hrgl_bench.envs.map_bench import format_map_benchmark, run_map_benchmark

        for n in (int(v) for v in args.sizes.split(",")):
            print(format_map_benchmark(run_map_benchmark(args.map_size, n)))
        return 0
    if args.target == "quadrotor":
        return _bench_quadrotor(args)
    if args.target != "env":
        print(f"unknown benchmark '{args.target}' (available: env, render, mcap, train, quadrotor)", file=sys.stderr)
        return 2
    rates = run_env_benchmark(tuple((args.maps or "urban,mahan").split(",")),
                              tuple(int(n) for n in args.sizes.split(",")), args.seconds)
    print(format_rates(rates))
    return 0


def _bench_quadrotor(args: argparse.Namespace) -> int:
    from hrgl_bench.envs.gridmap import SHIPPED_MAPS
    from hrgl_bench.envs.quadrotor.bench import format_quadrotor_rates, run_quadrotor_benchmark
    from hrgl_bench.envs.quadrotor.env import QuadrotorConfig

    maps = tuple(args.maps.split(",")) if args.maps else SHIPPED_MAPS
    try:
        quad = (QuadrotorConfig() if args.control_period is None
                else QuadrotorConfig(control_period=args.control_period))
    except ValueError as error:
        print(f"--control-period {args.control_period}: {error}", file=sys.stderr)
        return 2
    print(format_quadrotor_rates(run_quadrotor_benchmark(maps, args.seconds, quad)))
    return 0


def _export_scene(args: argparse.Namespace) -> int:
    from hrgl_bench.envs.gridmap import MapError, load_task_map
    from hrgl_bench.envs.quadrotor.scene import export_scene

    try:
        gmap = load_task_map(_map_task(args, args.map))
    except (MapError, ValueError) as exc:
        print(f"hrgl-bench export-scene: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {export_scene(gmap, args.dir)}")
    return 0


def _add_export_scene(sub) -> None:
    export = sub.add_parser("export-scene", help="write a map's MuJoCo scene as MJCF XML (for MuJoCo's viewer)")
    export.add_argument("map", help=MAP_HELP)
    export.add_argument("dir", help="directory to write the XML (and any assets) into")
    _add_map_options(export)
    export.set_defaults(handler=_export_scene)


def _map_info(args: argparse.Namespace) -> int:
    import warnings

    from hrgl_bench.envs.gridmap import MapError, format_report, load_task_map
    from hrgl_bench.envs.uavsim_png import MapImportWarning

    try:
        config = _map_task(args, args.map)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MapImportWarning)  # the report below lists the same
            gmap = load_task_map(config)
    except (MapError, ValueError) as exc:
        print(f"hrgl-bench map: {exc}", file=sys.stderr)
        return 1
    print(format_report(gmap, config.sensor_half_size, config.line_of_sight))
    if args.to_text:
        Path(args.to_text).write_text(gmap.to_text(), encoding="utf-8")
        print(f"wrote {args.to_text}")
    return 0


def _add_map_info(sub) -> None:
    info = sub.add_parser("map", help="load and validate a map (e.g. a uavSim PNG) and print what it holds")
    info.add_argument("map", help=MAP_HELP)
    info.add_argument("--to-text", default=None, metavar="TXT", help="also write it in the text format")
    _add_map_options(info)
    info.set_defaults(handler=_map_info)


def _bench_train(args: argparse.Namespace) -> int:
    from hrgl_bench.bench import format_training_rates, profile_training, training_rates

    map_name = (args.maps or "urban").split(",")[0]
    rates = training_rates(tuple(args.methods.split(",")), map_name, args.env_steps, device=args.device,
                           floor_seconds=max(args.seconds, 1.0))
    print(format_training_rates(rates))
    if args.profile:
        print(profile_training(args.profile, map_name))
    return 0


def _bench_render(args: argparse.Namespace) -> int:
    from hrgl_bench.envs.gridmap import load_map
    from hrgl_bench.envs.quadrotor.scene import build_scene
    from hrgl_bench.video import benchmark_render_fps

    print("| map | GL renderer | view | fps |")
    print("|---|---|---|---:|")
    for name in (args.maps or "urban,metropolis").split(","):
        scene = build_scene(load_map(name))
        model = scene.compile()
        r = benchmark_render_fps(model, args.width, args.height, args.frames,
                                 target_geom_ids=scene.target_geom_ids(model))
        rows = [*((f"{cam} ({args.width}x{args.height})", fps) for cam, fps in r["views"].items()),
                ("side by side", r["side_by_side_fps"]), ("H.264 encode only", r["encode_fps"]),
                ("render + encode to MP4", r["pipeline_fps"])]
        for view, fps in rows:
            print(f"| {name} | {r['gl_renderer']} | {view} | {fps:.1f} |")
        print(f"| {name} | | 60 s video at 30 fps | {r['seconds_per_minute_at_30fps']:.0f} s |")
    return 0


def _bench_mcap(args: argparse.Namespace) -> int:
    from hrgl_bench.video import benchmark_mcap_overhead

    print("| map | camera frame | us/step | bytes/step |")
    print("|---|---|---:|---:|")
    for name in (args.maps or "urban,metropolis").split(","):
        for image in (None, (320, 240)):
            r = benchmark_mcap_overhead(args.steps, name, image_size=image)
            label = "none" if image is None else f"JPEG {image[0]}x{image[1]}"
            print(f"| {name} | {label} | {r['us_per_step']:.0f} | {r['bytes_per_step']:.0f} |")
    return 0


def _inspect(args: argparse.Namespace) -> int:
    from hrgl_bench.logging.inspect import format_summary, summarise_mcap
    from hrgl_bench.logging.mcap_log import McapReadError

    try:
        print(format_summary(summarise_mcap(args.file)))
    except (OSError, McapReadError) as exc:
        print(f"hrgl-bench inspect: {exc}", file=sys.stderr)
        return 1
    return 0


def _add_demo(sub) -> None:
    demo = sub.add_parser("demo", help="roll out a reference policy on a map, print coverage, write a picture")
    demo.add_argument("--map", default="urban", help=MAP_HELP + " (default: urban)")
    demo.add_argument("--policy", default="greedy", help="greedy, boustrophedon or random (default: greedy)")
    demo.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    demo.add_argument("--out", default=None, help="PNG to write (default: demo-output/<map name>.png)")
    _add_map_options(demo)
    demo.set_defaults(handler=_demo)


def _add_bench(sub) -> None:
    bench = sub.add_parser("bench", help="benchmarks: env throughput, MuJoCo rendering fps, MCAP write cost")
    bench.add_argument("target", choices=["env", "render", "mcap", "train", "quadrotor", "map"],
                       help="what to benchmark")
    bench.add_argument("--map-size", type=int, default=512, help="map: side of the city map (default: 512)")
    bench.add_argument("--maps", default=None,
                       help="comma-separated maps (default: urban,mahan for env, urban,metropolis otherwise)")
    bench.add_argument("--sizes", default="1,64,1024", help="batched core sizes N (default: %(default)s)")
    bench.add_argument("--seconds", type=float, default=2.0, help="seconds per measurement (default: 2)")
    bench.add_argument("--width", type=int, default=640, help="render: width of each view (default: 640)")
    bench.add_argument("--height", type=int, default=480, help="render: height of each view (default: 480)")
    bench.add_argument("--frames", type=int, default=60, help="render: frames per measurement (default: 60)")
    bench.add_argument("--steps", type=int, default=2000, help="mcap: steps to log (default: 2000)")
    bench.add_argument("--methods", default="hrl,achmp,hrgl,flat", help="train: methods (default: %(default)s)")
    bench.add_argument("--env-steps", type=int, default=20_000, help="train: env steps per method (default: 20000)")
    bench.add_argument("--profile", default=None, metavar="METHOD", help="train: also profile one short run")
    bench.add_argument("--device", choices=["auto", "cpu", "cuda"], default="auto",
                       help="train: torch device of the learners (default: %(default)s)")
    bench.add_argument("--control-period", type=int, default=None,
                       help="quadrotor: physics steps per controller update (default: QuadrotorConfig.control_period)")
    bench.set_defaults(handler=_bench)


def _add_inspect(sub) -> None:
    inspect = sub.add_parser("inspect", help="summarise a rollout MCAP file: topics, counts, duration, metrics")
    inspect.add_argument("file", help="the .mcap file")
    inspect.set_defaults(handler=_inspect)


def _subcommands() -> tuple[Callable[[argparse._SubParsersAction], None], ...]:
    """Each entry adds one subcommand (or a group of them) to the parser; append new ones here."""
    from hrgl_bench.runner.commands import RUNNER_COMMANDS
    from hrgl_bench.transfer import TRANSFER_COMMANDS

    return (*RUNNER_COMMANDS, *TRANSFER_COMMANDS, _add_demo, _add_bench, _add_inspect, _add_export_scene,
            _add_map_info)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hrgl-bench", description=(
        "hrgl-bench: a benchmark for hierarchical RL on UAV coverage path planning (grid and MuJoCo quadrotor)."))
    parser.add_argument("--version", action="version", version=f"hrgl-bench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _subcommands():
        add(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings meant for users (a map import's dropped targets) as one line each, without a source line."""
    print(f"hrgl-bench: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    import warnings

    _default_gl()
    warnings.showwarning = _show_warning
    args = build_parser().parse_args(argv)
    handler: Handler = args.handler
    return handler(args)


if __name__ == "__main__":
    sys.exit(main())
