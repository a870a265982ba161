"""What every command of ``hrgl-bench`` shares: the parser class, the argument types, the map options, and how an
error becomes one line and an exit status.

Only cheap modules are imported here: every ``--help`` loads this module.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TypeVar

from hrgl_bench.envs.config import TaskConfig, task_config_for_map
from hrgl_bench.exit_codes import EXIT_OUTPUT, EXIT_USAGE
from hrgl_bench.extras import MissingExtraError

T = TypeVar("T")

# OSErrors about a path the user named (it is missing, or a file where a directory belongs): user input.
_USER_OS_ERRORS = (FileNotFoundError, IsADirectoryError, NotADirectoryError, FileExistsError)


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (usage is what ``--help`` is for) and exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


# ---------------------------------------------------------------------------------------------------------------
# Argument types
# ---------------------------------------------------------------------------------------------------------------

def checked_number(cast: Callable[[str], T], ok: Callable[[T], bool], wanted: str) -> Callable[[str], T]:
    """An argparse type: ``cast`` the text, then require ``ok(value)``; both failures say what was ``wanted``."""

    def parse(text: str) -> T:
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text}")
        return value

    return parse


positive_int = checked_number(int, lambda v: v >= 1, "an integer >= 1")
non_negative_int = checked_number(int, lambda v: v >= 0, "an integer >= 0")
positive_float = checked_number(float, lambda v: 0 < v < float("inf"), "a number > 0")


def comma_list(what: str, item: Callable[[str], T] = str) -> Callable[[str], tuple[T, ...]]:
    """An argparse type for ``a,b,c``: every item stripped and passed through ``item`` (which may refuse it with an
    ``ArgumentTypeError``); an empty item is refused, naming the ``what`` that was expected."""

    def parse(text: str) -> tuple[T, ...]:
        parts = [p.strip() for p in text.split(",")]
        if not all(parts):
            raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}")
        return tuple(item(p) for p in parts)

    return parse


def pair(what: str) -> Callable[[str], tuple[int, int]]:
    """An argparse type for two integers ``A,B``; ``what`` names the option in the error."""

    def parse(text: str) -> tuple[int, int]:
        try:
            a, b = (int(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be two integers 'A,B', got {text!r}") from None
        return a, b

    return parse


# ---------------------------------------------------------------------------------------------------------------
# One map and its task options (demo, map, export-scene)
# ---------------------------------------------------------------------------------------------------------------

MAP_HELP = ("shipped map name, a .txt map, a uavSim .png map (its targets from --targets or <stem>_target.png "
            "beside it) or generated:HxW:seed=S")


def add_map_options(parser: argparse.ArgumentParser) -> None:
    """The task options of every command that takes one map (see TaskConfig for their meaning)."""
    parser.add_argument("--targets", default=None, metavar="PNG", help="uavSim target PNG for a .png map")
    parser.add_argument("--random-targets", action="store_true", help="regenerate targets every episode")
    parser.add_argument("--line-of-sight", default=None, choices=["segment", "uavsim"],
                        help="line-of-sight rule (default: segment)")
    parser.add_argument("--sensor-half-size", type=int, default=None, help="camera half-size r (default: 2)")
    parser.add_argument("--start", type=pair("--start"), default=None, metavar="ROW,COL", help="fixed start cell")
    parser.add_argument("--battery", type=pair("--battery"), default=None, metavar="LO,HI",
                        help="battery range in actions (LO,LO for a fixed battery)")


def map_task(args: argparse.Namespace, map_spec: str) -> TaskConfig:
    """The TaskConfig for ``map_spec`` with the options of :func:`add_map_options`."""
    overrides = {"target_map": args.targets, "random_targets": args.random_targets or None,
                 "line_of_sight": args.line_of_sight, "sensor_half_size": args.sensor_half_size,
                 "start_cell": args.start, "battery_range": args.battery}
    return task_config_for_map(map_spec, **{k: v for k, v in overrides.items() if v is not None})


# ---------------------------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------------------------

def exit_code_for(exc: BaseException) -> int | None:
    """The exit status of an error the user can act on; None for anything else (a bug keeps its traceback)."""
    if isinstance(exc, _USER_OS_ERRORS):
        return EXIT_USAGE
    if isinstance(exc, (OSError, MissingExtraError)):
        return EXIT_OUTPUT
    # MapError, SuiteError, TaskConfigError, CheckpointError, ConfigError, TransferError and McapReadError are
    # ValueErrors.
    if isinstance(exc, ValueError):
        return EXIT_USAGE
    return None


def error_line(exc: BaseException) -> str:
    """One line saying what is wrong, naming the file for OS errors."""
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror}"
    return " ".join(str(exc).split()) or type(exc).__name__


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings meant for users (a map import's dropped targets) as one line each, without a source line."""
    print(f"hrgl-bench: warning: {message}", file=sys.stderr if file is None else file)
