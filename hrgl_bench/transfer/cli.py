"""The ``transfer`` and ``render`` commands and ``run``'s ``--transfer`` / ``--video`` switches.

:data:`TRANSFER_COMMANDS` are the subcommand adders the ``hrgl-bench`` parser calls; :func:`add_run_transfer_arguments`
and :func:`run_after_benchmark` are what the ``run`` command adds and does after a complete run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TextIO

from hrgl_bench.envs.quadrotor.disturbances import VARIANTS
from hrgl_bench.exit_codes import EXIT_OK, EXIT_OUTPUT, EXIT_USAGE
from hrgl_bench.runner.profiles import DEFAULT_PROFILE, PROFILES
from hrgl_bench.runner.results import OutputError
from hrgl_bench.storage import CheckpointError
from hrgl_bench.transfer.jobs import MODES, NOMINAL, TransferError
from hrgl_bench.transfer.render import VIDEO_DIR, RenderRequest, VideoSettings, render_request
from hrgl_bench.transfer.run import (
    DEFAULT_EPISODES,
    TransferOptions,
    print_tables,
    render_run_videos,
    run_transfer,
)
from hrgl_bench.transfer.tables import TRANSFER_DIR


def _names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected comma-separated names")
    return names


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return value


def _modes(text: str) -> tuple[str, ...]:
    if text == "both":
        return MODES
    if text not in MODES:
        raise argparse.ArgumentTypeError(f"expected discrete, subgoal or both, got {text}")
    return (text,)


def _variants(text: str) -> tuple[str, ...]:
    return () if text.strip() == "none" else _names(text)


def add_video_arguments(parser: argparse.ArgumentParser, width: int, height: int) -> None:
    parser.add_argument("--width", type=_positive, default=width, help="width of each view (default: %(default)s)")
    parser.add_argument("--height", type=_positive, default=height,
                        help="height of each view (default: %(default)s)")
    parser.add_argument("--fps", type=float, default=10.0, help="video frame rate (default: %(default)s)")
    parser.add_argument("--speed", type=float, default=10.0,
                        help="simulated seconds per video second (default: %(default)s)")


def video_settings(args: argparse.Namespace) -> VideoSettings:
    try:
        return VideoSettings(args.width, args.height, args.fps, args.speed)
    except ValueError as exc:
        raise TransferError(str(exc)) from None


def add_transfer_arguments(parser: argparse.ArgumentParser, *, standalone: bool) -> None:
    """The transfer options; ``standalone`` adds those ``run`` already has (--suite, --out, --profile...)."""
    prefix = "" if standalone else "transfer-"
    if standalone:
        parser.add_argument("--suite", required=True, type=_names, metavar="NAMES",
                            help="comma-separated suites whose run directory to evaluate")
        parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                            help="the run directory (default: the one `hrgl-bench run` uses, runs/<suites>-<profile>)")
        parser.add_argument("--profile", choices=list(PROFILES), default=DEFAULT_PROFILE,
                            help="profile of the run, for the default --out (default: %(default)s)")
        parser.add_argument("--methods", type=_names, default=None, metavar="NAMES",
                            help="evaluate only these methods (default: all)")
        parser.add_argument("--workers", type=int, default=2, metavar="N",
                            help="worker processes; 0 evaluates in this process (default: %(default)s)")
        parser.add_argument("--video", action="store_true",
                            help="also render one rollout per (suite, method) into DIR/videos/")
        add_video_arguments(parser, 480, 360)
    parser.add_argument(f"--{prefix}episodes", dest="transfer_episodes", type=_positive, default=DEFAULT_EPISODES,
                        metavar="N", help="episodes per job and variant (default: %(default)s)")
    parser.add_argument(f"--{prefix}mode", dest="transfer_mode", type=_modes, default=("discrete",),
                        metavar="MODE", help="discrete (the agent unchanged), subgoal (the high level's subgoals "
                                             "flown as waypoints) or both (default: discrete)")
    parser.add_argument(f"--{prefix}variants", dest="transfer_variants", type=_variants,
                        default=tuple(v for v in VARIANTS if v != NOMINAL), metavar="NAMES",
                        help="robustness variants, or none (default: " + ",".join(v for v in VARIANTS
                                                                                  if v != NOMINAL) + ")")
    parser.add_argument(f"--{prefix}mcap", dest="transfer_mcap", action="store_true",
                        help="log one rollout per (suite, method) to DIR/transfer/mcap/ for Foxglove")


def add_transfer_parser(sub) -> None:
    parser = sub.add_parser(
        "transfer", help="fly the grid-trained agents of a run in the MuJoCo quadrotor: transfer and robustness",
        description="Evaluate every complete job of the suites' run directory on the grid and in the MuJoCo "
                    "quadrotor variant on the same task (paired episodes), print per-suite transfer tables (grid "
                    "vs continuous coverage and their gap, milestone, flight time, energy, crashes, NFZ entries, "
                    "landing) and robustness tables (coverage under wind gusts, mass and thrust errors, position "
                    "noise), mean over seeds with 95% bootstrap CIs, and write them to DIR/transfer/.",
        epilog="example: hrgl-bench transfer --suite urban --profile quick --mode both --video")
    add_transfer_arguments(parser, standalone=True)
    parser.set_defaults(handler=_transfer_command)


def options_from_args(args: argparse.Namespace, *, video: bool, out: Path | None = None) -> TransferOptions:
    return TransferOptions(suites=tuple(args.suite), out=out if out is not None else args.out, profile=args.profile,
                           episodes=args.transfer_episodes, modes=tuple(args.transfer_mode),
                           variants=tuple(args.transfer_variants), methods=args.methods,
                           workers=args.workers, video=video, mcap=args.transfer_mcap,
                           video_settings=video_settings(args) if hasattr(args, "width") else None)


def transfer_command(options: TransferOptions, out_stream: TextIO, err: TextIO) -> int:
    """Run the transfer evaluation and print its tables; returns an exit status."""
    try:
        report = run_transfer(options, err)
    except (TransferError, CheckpointError, FileNotFoundError) as exc:
        print(f"hrgl-bench transfer: {exc}", file=err)
        return EXIT_USAGE
    except (OutputError, OSError) as exc:
        print(f"hrgl-bench transfer: cannot write the results: {exc}", file=err)
        return EXIT_OUTPUT
    print_tables(report, out_stream)
    print(f"hrgl-bench transfer: tables in {report.out / TRANSFER_DIR}"
          + (f", videos in {report.out / VIDEO_DIR}" if options.video else ""), file=err)
    return EXIT_OK


def _transfer_command(args: argparse.Namespace) -> int:
    try:
        options = options_from_args(args, video=args.video)
    except TransferError as exc:
        print(f"hrgl-bench transfer: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return transfer_command(options, sys.stdout, sys.stderr)


def add_render_parser(sub) -> None:
    parser = sub.add_parser(
        "render", help="render one evaluation rollout of a trained agent to an MP4 (MuJoCo, or the grid)",
        description="Fly one evaluation episode of a suite's method in the MuJoCo quadrotor and write an H.264 MP4 "
                    "with the top-down and chase views side by side (covered cells tinted, the trail, the current "
                    "subgoal and landmarks), or with --grid the grid rollout. Learned methods load the job's "
                    "checkpoint.pt from the run directory, or --checkpoint; classical references need none. The GL "
                    "renderer in use is logged to stderr.",
        epilog="example: hrgl-bench render --suite urban --method hrgl --out hrgl.mp4")
    parser.add_argument("--suite", required=True, metavar="NAME", help="suite whose task to fly")
    parser.add_argument("--method", required=True, metavar="NAME", help="a method of the suite")
    parser.add_argument("--checkpoint", type=Path, default=None, metavar="PATH",
                        help="the agent's checkpoint (default: the job's in the run directory)")
    parser.add_argument("--seed", type=int, default=None, metavar="S",
                        help="the job's seed (default: the suite's first); the episode is the evaluation's first")
    parser.add_argument("--run", type=Path, default=None, metavar="DIR",
                        help="run directory (default: runs/<suite>-<profile>)")
    parser.add_argument("--profile", choices=list(PROFILES), default=DEFAULT_PROFILE,
                        help="profile of the run, for the default --run (default: %(default)s)")
    parser.add_argument("--mode", choices=list(MODES), default="discrete", help="MuJoCo mode (default: discrete)")
    parser.add_argument("--variant", default=NOMINAL, help="robustness variant to fly in (default: nominal)")
    parser.add_argument("--grid", action="store_true", help="render the grid rollout instead")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE", help="the MP4 to write")
    parser.add_argument("--mcap", type=Path, default=None, metavar="FILE", help="also log the rollout to MCAP")
    add_video_arguments(parser, 640, 480)
    parser.set_defaults(handler=_render_command)


GRID_IGNORES = {"mode": "discrete", "variant": NOMINAL, "width": 640, "height": 480, "fps": 10.0, "speed": 10.0}
"""The MuJoCo-only options of ``render`` and their defaults: ``--grid`` draws the grid's own frames at their own
size and rate, so it refuses them rather than ignore them."""


def _grid_conflicts(args: argparse.Namespace) -> list[str]:
    return [f"--{key}" for key, default in GRID_IGNORES.items() if getattr(args, key) != default] if args.grid else []


def _render_command(args: argparse.Namespace) -> int:
    conflicts = _grid_conflicts(args)
    if conflicts:
        print(f"hrgl-bench render: --grid draws the grid rollout at its own size and frame rate and does not use "
              f"{', '.join(conflicts)}; leave them out, or drop --grid to fly it in MuJoCo", file=sys.stderr)
        return EXIT_USAGE
    try:
        request = RenderRequest(args.suite, args.method, args.out, args.checkpoint, args.seed, args.run,
                                args.profile, args.mode, args.variant, args.grid, args.mcap, video_settings(args))
        report = render_request(request, sys.stderr)
    except (TransferError, CheckpointError, FileNotFoundError) as exc:
        print(f"hrgl-bench render: {exc}", file=sys.stderr)
        return EXIT_USAGE
    metrics = report.metrics
    outcome = metrics.get("termination") or next(
        (word for word in ("landed", "crashed") if metrics.get(word)), "ended")
    print(f"wrote {report.video} ({report.frames} frames, {report.size[0]}x{report.size[1]}, {report.fps:g} fps)"
          + (f" and {report.mcap}" if report.mcap else "")
          + f": coverage {metrics.get('coverage', float('nan')):.1%}, {outcome}, {metrics.get('steps', 0)} steps, "
            f"{report.wall_time:.1f} s")
    return EXIT_OK


TRANSFER_COMMANDS = (add_transfer_parser, add_render_parser)
"""Subcommand adders for the ``hrgl-bench`` parser."""


def add_run_transfer_arguments(parser: argparse.ArgumentParser) -> None:
    """``run``'s switches: ``--transfer`` (the transfer evaluation after the run) and ``--video``."""
    group = parser.add_argument_group("transfer to MuJoCo (after the run)")
    group.add_argument("--transfer", action="store_true",
                       help="then evaluate every job in the MuJoCo quadrotor (see `hrgl-bench transfer`)")
    group.add_argument("--video", action="store_true",
                       help="then render one MuJoCo rollout per (suite, method) into OUT/videos/")
    add_transfer_arguments(group, standalone=False)


def run_after_benchmark(args: argparse.Namespace, out_stream: TextIO | None = None,
                        err: TextIO | None = None) -> int:
    """What ``run --transfer`` / ``run --video`` do once every job is complete; returns an exit status."""
    out_stream, err = out_stream or sys.stdout, err or sys.stderr
    options = options_from_args(args, video=args.video)
    if args.transfer:
        return transfer_command(options, out_stream, err)
    try:
        render_run_videos(options, err)
    except (TransferError, CheckpointError, FileNotFoundError) as exc:
        print(f"hrgl-bench run --video: {exc}", file=err)
        return EXIT_USAGE
    return EXIT_OK
