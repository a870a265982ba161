"""``hrgl-bench inspect``: summarise a rollout MCAP file."""

from __future__ import annotations

import argparse

from hrgl_bench.media.inspect import format_summary, summarise_mcap


def add_arguments(inspect: argparse.ArgumentParser) -> None:
    inspect.add_argument("file", help="the .mcap file")
    inspect.set_defaults(handler=inspect_command)


def inspect_command(args: argparse.Namespace) -> int:
    print(format_summary(summarise_mcap(args.file)))
    return 0
