"""The ``hrgl-bench`` command line: one module per command, found through :data:`COMMANDS`.

A command's module is imported only when that command runs (or shows its ``--help``), and its handler, named
as ``"module:function"``, only once its arguments parsed; so ``hrgl-bench --help`` and ``hrgl-bench run --help``
import neither torch nor MuJoCo (nor scipy, numba or matplotlib: ``tests/cli/test_help.py``). A command's arguments
and its handler share one module unless the handler needs a costly import (torch, MuJoCo, scipy, matplotlib):
then the handler sits in ``<command>_handlers.py`` and imports at its top, like every module of the package.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from hrgl_bench import __version__
from hrgl_bench.cli.args import Parser, error_line, exit_code_for, show_warning
from hrgl_bench.exit_codes import EXIT_INTERRUPTED
from hrgl_bench.gl import default_headless_gl

Handler = Callable[[argparse.Namespace], int]


@dataclass(frozen=True)
class Command:
    help: str
    """The line ``hrgl-bench --help`` shows."""
    arguments: str
    """``"module:function"``: adds the command's options to its parser and sets ``handler`` (a function, or a
    ``"module:function"`` imported once the arguments parsed)."""
    makes_parser: bool = False
    """The function takes the subparsers and adds the command's parser itself (the transfer package's parsers)."""


COMMANDS: dict[str, Command] = {
    "run": Command("train and evaluate every method of some suites over seeds, then print the tables",
                   "hrgl_bench.cli.runner:add_run"),
    "report": Command("rebuild and print the tables and plots of a run directory", "hrgl_bench.cli.runner:add_report"),
    "compare": Command("put several runs' rows of the same suite in one table and one plot (same statistics)",
                       "hrgl_bench.cli.compare:add_arguments"),
    "list": Command("list the suites, methods and profiles", "hrgl_bench.cli.runner:add_list"),
    "eval": Command("evaluate a saved agent (a job's checkpoint.pt) on a suite's task",
                    "hrgl_bench.cli.runner:add_eval"),
    "transfer": Command("fly the grid-trained agents of a run in the MuJoCo quadrotor: transfer and robustness",
                        "hrgl_bench.transfer.cli:add_transfer_parser", makes_parser=True),
    "render": Command("render one evaluation rollout of a trained agent to an MP4 (MuJoCo, or the grid)",
                      "hrgl_bench.transfer.cli:add_render_parser", makes_parser=True),
    "demo": Command("roll out a reference policy on a map, print coverage, write a picture",
                    "hrgl_bench.cli.demo:add_arguments"),
    "bench": Command("benchmarks: env and training throughput, MuJoCo, rendering, MCAP, making maps, soak",
                     "hrgl_bench.cli.bench:add_arguments"),
    "inspect": Command("summarise a rollout MCAP file: topics, counts, duration, metrics",
                       "hrgl_bench.cli.inspect:add_arguments"),
    "export-scene": Command("write a map's MuJoCo scene as MJCF XML (for MuJoCo's viewer)",
                            "hrgl_bench.cli.export_scene:add_arguments"),
    "map": Command("load and validate a map (e.g. a uavSim PNG) and print what it holds",
                   "hrgl_bench.cli.map:add_arguments"),
}
"""Every command, in the order ``--help`` lists them; a new command is one entry here and one module."""


def resolve(target: str | Callable) -> Callable:
    """The function a ``"module:function"`` names (a function is returned as it is)."""
    if callable(target):
        return target
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole parser, or with ``only`` a command's name, one where only that command has its options (the
    others are listed by name and help, so an unknown command still gets the list of valid ones)."""
    parser = Parser(prog="hrgl-bench", description=(
        "hrgl-bench: a benchmark for hierarchical RL on UAV coverage path planning (grid and MuJoCo quadrotor)."))
    parser.add_argument("--version", action="version", version=f"hrgl-bench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, command in COMMANDS.items():
        if only is not None and name != only:
            sub.add_parser(name, help=command.help)
        elif command.makes_parser:
            resolve(command.arguments)(sub)
        else:
            # The help line is the description too, unless the command writes a longer one.
            resolve(command.arguments)(sub.add_parser(name, help=command.help, description=command.help))
    return parser


def _command_in(argv: Sequence[str]) -> str | None:
    """The command ``argv`` names: its first word that is not an option (the top level has only options)."""
    return next((word for word in argv if not word.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command. A user error is one line on stderr and exit status 2 (bad input) or 3 (environment)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    default_headless_gl()
    warnings.showwarning = show_warning
    named = _command_in(argv)
    args = build_parser(named if named in COMMANDS else "").parse_args(argv)
    try:
        handler: Handler = resolve(args.handler)  # inside: a handler module may need a missing extra
        return handler(args)
    except KeyboardInterrupt:
        print(f"hrgl-bench {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        code = exit_code_for(exc)
        if code is None:
            raise
        print(f"hrgl-bench {args.command}: {error_line(exc)}", file=sys.stderr)
        return code
