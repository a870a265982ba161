"""The ``transfer`` and ``render`` commands' arguments and ``run``'s ``--transfer`` / ``--video`` switches.

:data:`TRANSFER_COMMANDS` are the subcommand adders the ``hrgl-bench`` parser calls; :func:`add_run_transfer_arguments`
is what the ``run`` command adds. What they do is in :mod:`hrgl_bench.transfer.cli_handlers`: this module imports
nothing costly, so every ``--help`` stays cheap.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hrgl_bench.envs.quadrotor.disturbances import VARIANTS
from hrgl_bench.runner.profiles import DEFAULT_PROFILE, PROFILES
from hrgl_bench.transfer.terms import DEFAULT_EPISODES, MCAP_IMAGE_HZ, MCAP_POSE_HZ, MODES, NOMINAL

HANDLERS = "hrgl_bench.transfer.cli_handlers"
"""The handlers, which load the evaluation (torch, MuJoCo), imported once the arguments parsed."""
DEFAULT_MODES = ("discrete",)
DEFAULT_VARIANTS = tuple(v for v in VARIANTS if v != NOMINAL)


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


def add_transfer_arguments(parser: argparse.ArgumentParser, *, standalone: bool) -> None:
    """The transfer options; ``standalone`` adds those ``run`` already has (--suite, --run, --profile...)."""
    prefix = "" if standalone else "transfer-"
    if standalone:
        parser.add_argument("--suite", required=True, type=_names, metavar="NAMES",
                            help="comma-separated suites whose run directory to evaluate")
        parser.add_argument("--run", "--out", dest="run", type=Path, default=None, metavar="DIR",
                            help="the run directory (default: the one `hrgl-bench run` uses, runs/<suites>-<profile>); "
                                 "--out: the former name, still accepted")
        parser.add_argument("--profile", choices=list(PROFILES), default=DEFAULT_PROFILE,
                            help="profile of the run, for the default --run (default: %(default)s)")
        parser.add_argument("--methods", type=_names, default=None, metavar="NAMES",
                            help="evaluate only these methods (default: all)")
        parser.add_argument("--workers", type=int, default=2, metavar="N",
                            help="worker processes; 0 evaluates in this process (default: %(default)s)")
        parser.add_argument("--video", action="store_true",
                            help="also render one rollout per (suite, method) into DIR/videos/")
        add_video_arguments(parser, 480, 360)
    parser.add_argument(f"--{prefix}episodes", dest="transfer_episodes", type=_positive, default=DEFAULT_EPISODES,
                        metavar="N", help="episodes per job and variant (default: %(default)s)")
    parser.add_argument(f"--{prefix}mode", dest="transfer_mode", type=_modes, default=DEFAULT_MODES,
                        metavar="MODE", help="discrete (the agent unchanged), subgoal (routes round the buildings: "
                                             "a hierarchy's subgoals, any other method's next k moves) or both "
                                             "(default: discrete)")
    parser.add_argument(f"--{prefix}variants", dest="transfer_variants", type=_variants,
                        default=DEFAULT_VARIANTS, metavar="NAMES",
                        help="robustness variants, or none (default: " + ",".join(DEFAULT_VARIANTS) + ")")
    parser.add_argument(f"--{prefix}mcap", dest="transfer_mcap", action="store_true",
                        help="log one rollout per (suite, method) to DIR/transfer/mcap/ for Foxglove")
    parser.add_argument(f"--{prefix}mcap-images", dest="transfer_mcap_images", action="store_true",
                        help=f"with --{prefix}mcap: chase-camera frames in those logs too ({MCAP_IMAGE_HZ:g} per "
                             "simulated second)")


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
    parser.set_defaults(handler=f"{HANDLERS}:transfer")


def add_render_parser(sub) -> None:
    parser = sub.add_parser(
        "render", help="render one evaluation rollout of a trained agent to an MP4 (MuJoCo, or the grid)",
        description="Fly one evaluation episode of a suite's method in the MuJoCo quadrotor and write an H.264 MP4 "
                    "with the top-down and chase views side by side (covered cells tinted, the trail, the current "
                    "subgoal and landmarks), or with --grid the grid rollout. Learned methods load the job's "
                    "checkpoint.pt from the run directory, or --checkpoint; classical references need none. The GL "
                    "renderer in use is logged to stderr.",
        epilog="examples: hrgl-bench render --suite urban --method hrgl --out hrgl.mp4; "
               "hrgl-bench render --suite urban --method greedy --mcap greedy.mcap --mcap-images")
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
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="the MP4 to write (needs the video extra); --out, --mcap or both")
    parser.add_argument("--mcap", type=Path, default=None, metavar="FILE",
                        help="log the rollout to MCAP for Foxglove (needs no video extra)")
    parser.add_argument("--mcap-pose-hz", type=float, default=MCAP_POSE_HZ, metavar="HZ",
                        help="MuJoCo: vehicle poses per simulated second in the MCAP log (default: %(default)s; "
                             "at most the 50 Hz control rate)")
    parser.add_argument("--mcap-images", action="store_true",
                        help="MuJoCo: also log chase-camera frames (at --mcap-image-hz) to /camera/image")
    parser.add_argument("--mcap-image-hz", type=float, default=MCAP_IMAGE_HZ, metavar="HZ",
                        help="camera frames per simulated second with --mcap-images (default: %(default)s)")
    add_video_arguments(parser, 640, 480)
    parser.set_defaults(handler=f"{HANDLERS}:render")


GRID_IGNORES = {"mode": "discrete", "variant": NOMINAL, "width": 640, "height": 480, "fps": 10.0, "speed": 10.0,
                "mcap_pose_hz": MCAP_POSE_HZ, "mcap_images": False, "mcap_image_hz": MCAP_IMAGE_HZ}
"""The MuJoCo-only options of ``render`` and their defaults: ``--grid`` draws the grid's own frames at their own
size and rate, so it refuses them rather than ignore them."""


TRANSFER_COMMANDS = (add_transfer_parser, add_render_parser)
"""Subcommand adders for the ``hrgl-bench`` parser."""


def unused_run_transfer_options(args: argparse.Namespace) -> list[str]:
    """``run``'s ``--transfer-*`` options given where nothing reads them: the episodes, modes and variants without
    ``--transfer``, the MCAP switch without ``--transfer`` or ``--video``."""
    given = {"--transfer-episodes": args.transfer_episodes != DEFAULT_EPISODES,
             "--transfer-mode": tuple(args.transfer_mode) != DEFAULT_MODES,
             "--transfer-variants": tuple(args.transfer_variants) != DEFAULT_VARIANTS}
    unused = [] if args.transfer else [option for option, set_ in given.items() if set_]
    if args.transfer_mcap and not (args.transfer or args.video):
        unused.append("--transfer-mcap")
    return unused


def add_run_transfer_arguments(parser: argparse.ArgumentParser) -> None:
    """``run``'s switches: ``--transfer`` (the transfer evaluation after the run) and ``--video``."""
    group = parser.add_argument_group("transfer to MuJoCo (after the run)")
    group.add_argument("--transfer", action="store_true",
                       help="then evaluate every job in the MuJoCo quadrotor (see `hrgl-bench transfer`)")
    group.add_argument("--video", action="store_true",
                       help="then render one MuJoCo rollout per (suite, method) into OUT/videos/")
    add_transfer_arguments(group, standalone=False)


