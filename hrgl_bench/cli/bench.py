"""``hrgl-bench bench TARGET``: one sub-command per benchmark, each with its own options (their handlers, which
import torch or MuJoCo, are in :mod:`hrgl_bench.cli.bench_handlers`)."""

from __future__ import annotations

import argparse

from hrgl_bench.agents.registry import LEARNED
from hrgl_bench.cli.args import comma_list, non_negative_int, positive_float, positive_int
from hrgl_bench.maps.shipped import SHIPPED_MAPS

HANDLERS = "hrgl_bench.cli.bench_handlers"
HANDLER_MODULES = {"sb3": "hrgl_bench.cli.bench_sb3_handlers"}
"""Targets whose handler needs an optional extra: a module of its own, which imports it at its top."""
map_names = comma_list("map names or paths")
sizes = comma_list("integers >= 1", positive_int)


def learned_method(name: str) -> str:
    """An argparse type: the name of a learned method."""
    if name not in LEARNED:
        raise argparse.ArgumentTypeError(f"unknown learned method {name!r} (valid: {', '.join(LEARNED)})")
    return name


def _maps(parser: argparse.ArgumentParser, default: tuple[str, ...], what: str = "maps") -> None:
    parser.add_argument("--maps", type=map_names, default=default,
                        help=f"comma-separated {what} (default: {','.join(default)})")


def _seconds(parser: argparse.ArgumentParser, what: str = "seconds per measurement", default: float = 2.0) -> None:
    parser.add_argument("--seconds", type=positive_float, default=default, help=f"{what} (default: {default:g})")


def _env(env: argparse.ArgumentParser) -> None:
    _maps(env, ("urban", "mahan"))
    env.add_argument("--sizes", type=sizes, default=(1, 64, 1024), help="batched core sizes N (default: 1,64,1024)")
    _seconds(env)


def _sb3(sb3: argparse.ArgumentParser) -> None:
    _maps(sb3, ("urban",))
    sb3.add_argument("--sizes", type=sizes, default=(64, 1024), help="numbers of envs N (default: 64,1024)")
    _seconds(sb3, "seconds per size, split among the three measurements in alternating rounds", 6.0)


def _train(train: argparse.ArgumentParser) -> None:
    _maps(train, ("urban",), "maps (the first is trained on)")
    train.add_argument("--methods", type=comma_list("method names", learned_method), default=LEARNED,
                       help=f"methods (default: {','.join(LEARNED)})")
    train.add_argument("--env-steps", type=positive_int, default=20_000,
                       help="env steps per method (default: 20000)")
    _seconds(train, "seconds of each update floor measurement, at least 1")
    # --profile is the former name: everywhere else --profile is a training budget (smoke, quick, ...).
    train.add_argument("--cprofile", "--profile", dest="cprofile", default=None, metavar="METHOD",
                       help="also run cProfile over one short run of METHOD and print where its time goes "
                            "(--profile: the former name, still accepted)")
    # Checked when training starts (a choices= list would import torch's module for --help).
    train.add_argument("--device", default="auto", metavar="DEVICE",
                       help="torch device of the learners: auto, cpu or cuda (default: %(default)s)")


def _render(render: argparse.ArgumentParser) -> None:
    _maps(render, ("urban", "metropolis"))
    render.add_argument("--width", type=positive_int, default=640, help="width of each view (default: 640)")
    render.add_argument("--height", type=positive_int, default=480, help="height of each view (default: 480)")
    render.add_argument("--frames", type=positive_int, default=60, help="frames per measurement (default: 60)")


def _mcap(mcap: argparse.ArgumentParser) -> None:
    _maps(mcap, ("urban", "metropolis"))
    mcap.add_argument("--steps", type=positive_int, default=2000, help="steps to log (default: 2000)")


def _quadrotor(quadrotor: argparse.ArgumentParser) -> None:
    _maps(quadrotor, SHIPPED_MAPS)
    _seconds(quadrotor)
    quadrotor.add_argument("--control-period", type=positive_int, default=None,
                           help="physics steps per controller update (default: QuadrotorConfig.control_period)")


def _map(city: argparse.ArgumentParser) -> None:
    city.add_argument("--map-size", type=positive_int, default=512, help="side of the city map (default: 512)")
    city.add_argument("--sizes", type=sizes, default=(1, 64, 1024),
                      help="numbers of envs to build, one fresh process each (default: 1,64,1024)")


def _generated(gen: argparse.ArgumentParser) -> None:
    gen.add_argument("--map-size", type=positive_int, default=512, help="side of the generated map (default: 512)")
    gen.add_argument("--seed", type=non_negative_int, default=1, help="the generator's seed (default: 1)")
    gen.add_argument("--envs", type=positive_int, default=64, help="envs in the batched core (default: 64)")
    gen.add_argument("--steps", type=positive_int, default=300, help="batched steps to time (default: 300)")
    gen.add_argument("--repeats", type=positive_int, default=3,
                     help="fresh processes per map, alternating with the reference (default: 3)")


def _soak(soak: argparse.ArgumentParser) -> None:
    _maps(soak, SHIPPED_MAPS)
    soak.add_argument("--grid-steps", type=positive_int, default=10_000_000,
                      help="batched grid env-steps per map (default: 10^7)")
    soak.add_argument("--mujoco-actions", type=non_negative_int, default=100_000,
                      help="MuJoCo actions per map, 0 for none (default: 10^5)")


TARGETS = {
    "env": (_env, "env-steps/s of the single env and the batched core, beside MiniGrid"),
    "sb3": (_sb3, "env-steps/s through the SB3 VecEnv adapter, as a ratio of the batched core's in the same run"),
    "train": (_train, "training throughput of each method, against a bare-torch update floor"),
    "render": (_render, "MuJoCo rendering and H.264 encoding fps of a video's views"),
    "mcap": (_mcap, "per-step cost and size of an MCAP rollout log"),
    "quadrotor": (_quadrotor, "MuJoCo physics rate and the quadrotor env's real-time factor"),
    "map": (_map, "time and peak memory to load a big city map and build a batched core"),
    "generated": (_generated, "time to generate a city map, build a batched core and step it, beside a text city"),
    "soak": (_soak, "invariants over millions of random steps (exit 1 on a violation)"),
}
"""Each target: the function adding its options, and its help line."""


def add_arguments(bench: argparse.ArgumentParser) -> None:
    targets = bench.add_subparsers(dest="target", required=True, metavar="TARGET",
                                   help="what to benchmark: " + ", ".join(TARGETS))
    for name, (add, help_line) in TARGETS.items():
        parser = targets.add_parser(name, help=help_line, description=help_line)
        add(parser)
        parser.set_defaults(handler=f"{HANDLER_MODULES.get(name, HANDLERS)}:run_{name}")
