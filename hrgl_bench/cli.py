"""The ``hrgl-bench`` command line."""

from __future__ import annotations

import argparse
import errno
import os
import sys
from collections.abc import Callable
from pathlib import Path

from hrgl_bench import __version__
from hrgl_bench.agents.registry import LEARNED

Handler = Callable[[argparse.Namespace], int]

EXIT_USAGE = 2
"""Bad user input: an argument, a file named on the command line, a suite, a map, a checkpoint."""
EXIT_ENVIRONMENT = 3
"""The environment failed us: a file that cannot be written (full disk, permissions), a missing library."""
# OSErrors about a path the user named (it is missing, or a file where a directory belongs): user input.
_USER_OS_ERRORS = (FileNotFoundError, IsADirectoryError, NotADirectoryError, FileExistsError)


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (usage is what ``--help`` is for) and exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


def exit_code_for(exc: BaseException) -> int | None:
    """The exit status of an error the user can act on; None for anything else (a bug keeps its traceback)."""
    from hrgl_bench.media.mcap_log import McapReadError

    if isinstance(exc, _USER_OS_ERRORS):
        return EXIT_USAGE
    if isinstance(exc, OSError):
        return EXIT_ENVIRONMENT
    # MapError, SuiteError, TaskConfigError, CheckpointError, ConfigError and TransferError are ValueErrors.
    if isinstance(exc, ValueError | McapReadError):
        return EXIT_USAGE
    return None


def error_line(exc: BaseException) -> str:
    """One line saying what is wrong, naming the file for OS errors."""
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror}"
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text


def _checked_number(cast, ok, wanted: str):
    """An argparse type: ``cast`` the text, then require ``ok(value)``; both failures say what was ``wanted``."""

    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text}")
        return value

    return parse


_positive_int = _checked_number(int, lambda v: v >= 1, "an integer >= 1")
_non_negative_int = _checked_number(int, lambda v: v >= 0, "an integer >= 0")
_positive_float = _checked_number(float, lambda v: 0 < v < float("inf"), "a number > 0")


def _sizes(text: str) -> tuple[int, ...]:
    parts = [p.strip() for p in text.split(",")]
    if not all(parts):
        raise argparse.ArgumentTypeError(f"expected comma-separated integers >= 1, got {text!r}")
    return tuple(_positive_int(p) for p in parts)


def _map_names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(","))
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected comma-separated map names or paths, got {text!r}")
    return names


def _method_names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(","))
    unknown = [n for n in names if n not in LEARNED]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown learned method {unknown[0]!r} (valid: {', '.join(LEARNED)})")
    return names


def _check_maps(names: tuple[str, ...]) -> None:
    """Load every map before a benchmark starts, so a bad name fails in a second, not after minutes."""
    from hrgl_bench.maps.loader import load_map

    for name in names:
        load_map(name)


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
    from hrgl_bench.agents.planners import make_reference_policy
    from hrgl_bench.envs.grid.core import GridCore
    from hrgl_bench.envs.grid.render import render_map_rgb, save_png
    from hrgl_bench.experiment.evaluate import run_episodes

    policy = make_reference_policy(args.policy, seed=args.seed)
    config = _map_task(args, args.map)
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
                           title=f"{core.map.name}: {args.policy}, coverage {record['coverage']:.1%}")
    save_png(image, out)
    print(f"wrote {out}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from hrgl_bench.bench import format_rates, run_env_benchmark

    if args.maps:
        _check_maps(args.maps)
    if args.target == "soak":
        return _bench_soak(args)
    if args.target == "render":
        return _bench_render(args)
    if args.target == "mcap":
        return _bench_mcap(args)
    if args.target == "train":
        return _bench_train(args)
    if args.target == "map":
        from hrgl_bench.envs.map_bench import format_map_benchmark, run_map_benchmark

        for n in args.sizes:
            print(format_map_benchmark(run_map_benchmark(args.map_size, n)))
        return 0
    if args.target == "quadrotor":
        return _bench_quadrotor(args)
    if args.target != "env":
        print(f"unknown benchmark '{args.target}' (available: env, render, mcap, train, quadrotor)", file=sys.stderr)
        return 2
    rates = run_env_benchmark(args.maps or ("urban", "mahan"), args.sizes, args.seconds)
    print(format_rates(rates))
    return 0


def _bench_soak(args: argparse.Namespace) -> int:
    from hrgl_bench.maps.loader import SHIPPED_MAPS
    from hrgl_bench.soak import format_soak, soak_grid, soak_mujoco

    results = []
    for name in args.maps or SHIPPED_MAPS:
        results.append(soak_grid(name, args.grid_steps))
        print(format_soak(results[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
        if args.mujoco_actions:
            results.append(soak_mujoco(name, args.mujoco_actions))
            print(format_soak(results[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
    print(format_soak(results))
    return 0 if all(r.violations == 0 for r in results) else 1


def _bench_quadrotor(args: argparse.Namespace) -> int:
    from hrgl_bench.envs.quadrotor.bench import format_quadrotor_rates, run_quadrotor_benchmark
    from hrgl_bench.envs.quadrotor.env import QuadrotorConfig
    from hrgl_bench.maps.loader import SHIPPED_MAPS

    maps = args.maps or SHIPPED_MAPS
    try:
        quad = (QuadrotorConfig() if args.control_period is None
                else QuadrotorConfig(control_period=args.control_period))
    except ValueError as error:
        print(f"--control-period {args.control_period}: {error}", file=sys.stderr)
        return 2
    print(format_quadrotor_rates(run_quadrotor_benchmark(maps, args.seconds, quad)))
    return 0


def _export_scene(args: argparse.Namespace) -> int:
    from hrgl_bench.envs.quadrotor.scene import export_scene
    from hrgl_bench.envs.task_map import load_task_map

    target = Path(args.dir)
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "exists and is not a directory (export-scene writes a directory)",
                                 str(target))
    gmap = load_task_map(_map_task(args, args.map))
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

    from hrgl_bench.envs.task_map import load_task_map
    from hrgl_bench.maps.uavsim_png import MapImportWarning
    from hrgl_bench.maps.validation import format_report
    from hrgl_bench.storage import atomic_write_text

    config = _map_task(args, args.map)  # a bad map or option: one line and exit 2 (see main)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapImportWarning)  # the report below lists the same
        gmap = load_task_map(config)
    print(format_report(gmap, config.sensor_half_size, config.line_of_sight))
    if args.to_text:
        atomic_write_text(args.to_text, gmap.to_text())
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

    map_name = (args.maps or ("urban",))[0]
    rates = training_rates(args.methods, map_name, args.env_steps, device=args.device,
                           floor_seconds=max(args.seconds, 1.0))
    print(format_training_rates(rates))
    if args.profile:
        print(profile_training(args.profile, map_name))
    return 0


def _bench_render(args: argparse.Namespace) -> int:
    from hrgl_bench.envs.quadrotor.scene import build_scene
    from hrgl_bench.maps.loader import load_map
    from hrgl_bench.media.video import benchmark_render_fps

    print("| map | GL renderer | view | fps |")
    print("|---|---|---|---:|")
    for name in args.maps or ("urban", "metropolis"):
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
    from hrgl_bench.media.video import benchmark_mcap_overhead

    print("| map | camera frame | us/step | bytes/step |")
    print("|---|---|---:|---:|")
    for name in args.maps or ("urban", "metropolis"):
        for image in (None, (320, 240)):
            r = benchmark_mcap_overhead(args.steps, name, image_size=image)
            label = "none" if image is None else f"JPEG {image[0]}x{image[1]}"
            print(f"| {name} | {label} | {r['us_per_step']:.0f} | {r['bytes_per_step']:.0f} |")
    return 0


def _inspect(args: argparse.Namespace) -> int:
    from hrgl_bench.media.inspect import format_summary, summarise_mcap

    print(format_summary(summarise_mcap(args.file)))
    return 0


def _add_demo(sub) -> None:
    demo = sub.add_parser("demo", help="roll out a reference policy on a map, print coverage, write a picture")
    demo.add_argument("--map", default="urban", help=MAP_HELP + " (default: urban)")
    demo.add_argument("--policy", default="greedy", help="greedy, boustrophedon or random (default: greedy)")
    demo.add_argument("--seed", type=_non_negative_int, default=0, help="episode seed (default: 0)")
    demo.add_argument("--out", default=None, help="PNG to write (default: demo-output/<map name>.png)")
    _add_map_options(demo)
    demo.set_defaults(handler=_demo)


def _add_bench(sub) -> None:
    bench = sub.add_parser("bench", help="benchmarks: env throughput, MuJoCo rendering fps, MCAP write cost")
    bench.add_argument("target", choices=["env", "render", "mcap", "train", "quadrotor", "map", "soak"],
                       help="what to benchmark (soak: invariants over millions of random steps)")
    bench.add_argument("--map-size", type=_positive_int, default=512,
                       help="map: side of the city map (default: 512)")
    bench.add_argument("--maps", type=_map_names, default=None,
                       help="comma-separated maps (default: urban,mahan for env, urban,metropolis for render and "
                            "mcap, every shipped map for quadrotor and soak)")
    bench.add_argument("--sizes", type=_sizes, default=(1, 64, 1024), help="batched core sizes N (default: 1,64,1024)")
    bench.add_argument("--seconds", type=_positive_float, default=2.0, help="seconds per measurement (default: 2)")
    bench.add_argument("--width", type=_positive_int, default=640, help="render: width of each view (default: 640)")
    bench.add_argument("--height", type=_positive_int, default=480, help="render: height of each view (default: 480)")
    bench.add_argument("--frames", type=_positive_int, default=60, help="render: frames per measurement (default: 60)")
    bench.add_argument("--steps", type=_positive_int, default=2000, help="mcap: steps to log (default: 2000)")
    bench.add_argument("--methods", type=_method_names, default=LEARNED,
                       help=f"train: methods (default: {','.join(LEARNED)})")
    bench.add_argument("--env-steps", type=_positive_int, default=20_000,
                       help="train: env steps per method (default: 20000)")
    bench.add_argument("--grid-steps", type=_positive_int, default=10_000_000,
                       help="soak: batched grid env-steps per map (default: 10^7)")
    bench.add_argument("--mujoco-actions", type=_non_negative_int, default=100_000,
                       help="soak: MuJoCo actions per map (default: 10^5)")
    bench.add_argument("--profile", default=None, metavar="METHOD", help="train: also profile one short run")
    bench.add_argument("--device", choices=["auto", "cpu", "cuda"], default="auto",
                       help="train: torch device of the learners (default: %(default)s)")
    bench.add_argument("--control-period", type=_positive_int, default=None,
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
    parser = _Parser(prog="hrgl-bench", description=(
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
    """Run one command. A user error is one line on stderr and exit status 2 (bad input) or 3 (environment)."""
    import warnings

    _default_gl()
    warnings.showwarning = _show_warning
    args = build_parser().parse_args(argv)
    handler: Handler = args.handler
    try:
        return handler(args)
    except KeyboardInterrupt:
        print(f"hrgl-bench {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        code = exit_code_for(exc)
        if code is None:
            raise
        print(f"hrgl-bench {args.command}: {error_line(exc)}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
