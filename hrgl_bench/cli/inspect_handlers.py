"""What ``hrgl-bench inspect`` does (its arguments: :mod:`hrgl_bench.cli.inspect`)."""

from __future__ import annotations

import argparse

from hrgl_bench.media.inspect import format_summary, summarise_mcap


def inspect_command(args: argparse.Namespace) -> int:
    print(format_summary(summarise_mcap(args.file)))
    return 0
