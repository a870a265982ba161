"""What the ``transfer`` and ``render`` commands and ``run --transfer`` / ``run --video`` do (their arguments are in
:mod:`hrgl_bench.transfer.cli`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TextIO

from hrgl_bench.exit_codes import EXIT_OK, EXIT_OUTPUT, EXIT_USAGE
from hrgl_bench.media.video import VideoExtraMissing, imageio_ffmpeg
from hrgl_bench.runner.results import OutputError
from hrgl_bench.storage import CheckpointError
from hrgl_bench.transfer.cli import GRID_IGNORES
from hrgl_bench.transfer.render import VIDEO_DIR, McapSettings, RenderRequest, VideoSettings, render_request
from hrgl_bench.transfer.run import TransferOptions, print_tables, render_run_videos, run_transfer
from hrgl_bench.transfer.tables import TRANSFER_DIR
from hrgl_bench.transfer.terms import MCAP_IMAGE_HZ, MCAP_POSE_HZ, TransferError


def video_settings(args: argparse.Namespace) -> VideoSettings:
    try:
        return VideoSettings(args.width, args.height, args.fps, args.speed)
    except ValueError as exc:
        raise TransferError(str(exc)) from None


def options_from_args(args: argparse.Namespace, *, video: bool, out: Path | None = None) -> TransferOptions:
    if args.transfer_mcap_images and not args.transfer_mcap:
        prefix = "transfer-" if hasattr(args, "transfer") else ""  # run's --transfer-* options, or transfer's own
        raise TransferError(f"--{prefix}mcap-images puts camera frames into the MCAP logs: give --{prefix}mcap too")
    return TransferOptions(suites=tuple(args.suite), out=out if out is not None else args.run, profile=args.profile,
                           episodes=args.transfer_episodes, modes=tuple(args.transfer_mode),
                           variants=tuple(args.transfer_variants), methods=args.methods,
                           workers=args.workers, video=video, mcap=args.transfer_mcap,
                           mcap_images=args.transfer_mcap_images,
                           video_settings=video_settings(args) if hasattr(args, "width") else None)


def video_extra_problem(video: bool) -> str | None:
    """Why videos cannot be written here, in one line (checked before any work: a transfer runs for minutes
    before its videos); None when they can or none are asked for."""
    if not video:
        return None
    try:
        imageio_ffmpeg()
    except VideoExtraMissing as exc:
        return f"{exc} (or leave --video out)"
    return None


def transfer_command(options: TransferOptions, out_stream: TextIO, err: TextIO) -> int:
    """Run the transfer evaluation and print its tables; returns an exit status."""
    problem = video_extra_problem(options.video)
    if problem:
        print(f"hrgl-bench transfer: {problem}", file=err)
        return EXIT_USAGE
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


def transfer(args: argparse.Namespace) -> int:
    try:
        options = options_from_args(args, video=args.video)
    except TransferError as exc:
        print(f"hrgl-bench transfer: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return transfer_command(options, sys.stdout, sys.stderr)


def _grid_conflicts(args: argparse.Namespace) -> list[str]:
    return [f"--{key}" for key, default in GRID_IGNORES.items() if getattr(args, key) != default] if args.grid else []


MCAP_OPTIONS = {"pose_hz": "--mcap-pose-hz", "image_hz": "--mcap-image-hz"}
"""The ``render`` option of each :class:`McapSettings` field that can be out of range."""


def mcap_settings(args: argparse.Namespace) -> McapSettings:
    try:
        return McapSettings(args.mcap_pose_hz, args.mcap_images, args.mcap_image_hz)
    except ValueError as exc:  # "pose_hz must be ...": say it with the option's name
        field, _, rest = str(exc).partition(" ")
        raise TransferError(f"{MCAP_OPTIONS.get(field, field)} {rest}") from None


def _render_outputs_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the outputs asked for, in one line (None: nothing)."""
    if args.out is None and args.mcap is None:
        return "give --out FILE.mp4, --mcap FILE.mcap or both"
    if args.mcap is None and (args.mcap_images or args.mcap_pose_hz != MCAP_POSE_HZ
                              or args.mcap_image_hz != MCAP_IMAGE_HZ):
        return "--mcap-images, --mcap-pose-hz and --mcap-image-hz shape the MCAP log: give --mcap FILE.mcap too"
    return None


def render(args: argparse.Namespace) -> int:
    conflicts = _grid_conflicts(args)
    if conflicts:
        print(f"hrgl-bench render: --grid draws the grid rollout at its own size and frame rate and does not use "
              f"{', '.join(conflicts)}; leave them out, or drop --grid to fly it in MuJoCo", file=sys.stderr)
        return EXIT_USAGE
    problem = _render_outputs_problem(args)
    if problem:
        print(f"hrgl-bench render: {problem}", file=sys.stderr)
        return EXIT_USAGE
    try:
        request = RenderRequest(args.suite, args.method, args.out, args.checkpoint, args.seed, args.run,
                                args.profile, args.mode, args.variant, args.grid, args.mcap, video_settings(args),
                                mcap_settings=mcap_settings(args))
        report = render_request(request, sys.stderr)
    except (TransferError, CheckpointError, FileNotFoundError) as exc:
        print(f"hrgl-bench render: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except VideoExtraMissing as exc:
        print(f"hrgl-bench render: {exc} (or leave --out out and log --mcap only)", file=sys.stderr)
        return EXIT_USAGE
    metrics = report.metrics
    outcome = metrics.get("termination") or next(
        (word for word in ("landed", "crashed") if metrics.get(word)), "ended")
    wrote = [f"{report.video} ({report.frames} frames, {report.size[0]}x{report.size[1]}, {report.fps:g} fps)"
             if report.video else "", str(report.mcap) if report.mcap else ""]
    print(f"wrote {' and '.join(w for w in wrote if w)}"
          + f": coverage {metrics.get('coverage', float('nan')):.1%}, {outcome}, {metrics.get('steps', 0)} steps, "
            f"{report.wall_time:.1f} s")
    return EXIT_OK


def run_after_benchmark(args: argparse.Namespace, out_stream: TextIO | None = None,
                        err: TextIO | None = None) -> int:
    """What ``run --transfer`` / ``run --video`` do once every job is complete; returns an exit status."""
    out_stream, err = out_stream or sys.stdout, err or sys.stderr
    options = options_from_args(args, video=args.video)
    if args.transfer:
        return transfer_command(options, out_stream, err)
    problem = video_extra_problem(options.video)
    if problem:
        print(f"hrgl-bench run --video: {problem}", file=err)
        return EXIT_USAGE
    try:
        render_run_videos(options, err)
    except (TransferError, CheckpointError, FileNotFoundError) as exc:
        print(f"hrgl-bench run --video: {exc}", file=err)
        return EXIT_USAGE
    return EXIT_OK
