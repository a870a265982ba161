"""What each ``hrgl-bench bench`` target does: ``run_<target>`` (see :mod:`hrgl_bench.cli.bench` for their options)."""

from __future__ import annotations

import argparse
import sys

from hrgl_bench.bench.env import format_rates, run_env_benchmark
from hrgl_bench.bench.generated import format_generated_benchmark, run_generated_benchmark
from hrgl_bench.bench.map import format_map_benchmark, run_map_benchmark
from hrgl_bench.bench.mcap import benchmark_mcap_overhead
from hrgl_bench.bench.quadrotor import format_quadrotor_rates, run_quadrotor_benchmark
from hrgl_bench.bench.render import benchmark_render_fps
from hrgl_bench.bench.soak import format_soak, soak_grid, soak_mujoco
from hrgl_bench.bench.train import format_training_rates, profile_training, training_rates
from hrgl_bench.envs.quadrotor.config import QuadrotorConfig
from hrgl_bench.envs.quadrotor.scene import build_scene
from hrgl_bench.exit_codes import EXIT_FAILED, EXIT_OK
from hrgl_bench.maps.loader import load_map


def check_maps(names: tuple[str, ...]) -> None:
    """Load every map before a benchmark starts, so a bad name fails in a second, not after minutes."""
    for name in names:
        load_map(name)


def run_env(args: argparse.Namespace) -> int:
    check_maps(args.maps)
    print(format_rates(run_env_benchmark(args.maps, args.sizes, args.seconds)))
    return EXIT_OK


def run_train(args: argparse.Namespace) -> int:
    check_maps(args.maps)
    map_name = args.maps[0]
    rates = training_rates(args.methods, map_name, args.env_steps, device=args.device,
                           floor_seconds=max(args.seconds, 1.0))
    print(format_training_rates(rates))
    if args.cprofile:
        print(profile_training(args.cprofile, map_name))
    return EXIT_OK


def run_render(args: argparse.Namespace) -> int:
    check_maps(args.maps)
    print("| map | GL renderer | view | fps |")
    print("|---|---|---|---:|")
    for name in args.maps:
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
    return EXIT_OK


def run_mcap(args: argparse.Namespace) -> int:
    check_maps(args.maps)
    print("| map | camera frame | us/step | bytes/step |")
    print("|---|---|---:|---:|")
    for name in args.maps:
        for image in (None, (320, 240)):
            r = benchmark_mcap_overhead(args.steps, name, image_size=image)
            label = "none" if image is None else f"JPEG {image[0]}x{image[1]}"
            print(f"| {name} | {label} | {r['us_per_step']:.0f} | {r['bytes_per_step']:.0f} |")
    return EXIT_OK


def run_quadrotor(args: argparse.Namespace) -> int:
    check_maps(args.maps)
    try:
        quad = (QuadrotorConfig() if args.control_period is None
                else QuadrotorConfig(control_period=args.control_period))
    except ValueError as error:
        raise ValueError(f"--control-period {args.control_period}: {error}") from None
    print(format_quadrotor_rates(run_quadrotor_benchmark(args.maps, args.seconds, quad)))
    return EXIT_OK


def run_map(args: argparse.Namespace) -> int:
    for n in args.sizes:
        print(format_map_benchmark(run_map_benchmark(args.map_size, n)))
    return EXIT_OK


def run_generated(args: argparse.Namespace) -> int:
    result = run_generated_benchmark(args.map_size, args.seed, args.envs, args.steps, args.repeats)
    print(format_generated_benchmark(result))
    return EXIT_OK


def run_soak(args: argparse.Namespace) -> int:
    check_maps(args.maps)
    results = []
    for name in args.maps:
        results.append(soak_grid(name, args.grid_steps))
        print(format_soak(results[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
        if args.mujoco_actions:
            results.append(soak_mujoco(name, args.mujoco_actions))
            print(format_soak(results[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
    print(format_soak(results))
    return EXIT_OK if all(r.violations == 0 for r in results) else EXIT_FAILED
