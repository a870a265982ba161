"""``hrgl-bench map``: load and validate a map (e.g. a uavSim PNG) and print what it holds (its arguments; the
handler, which writes through :mod:`hrgl_bench.storage` and so imports torch, is in
:mod:`hrgl_bench.cli.map_handlers`)."""

from __future__ import annotations

import argparse

from hrgl_bench.cli.args import MAP_HELP, add_map_options


def add_arguments(info: argparse.ArgumentParser) -> None:
    info.add_argument("map", help=MAP_HELP)
    info.add_argument("--to-text", default=None, metavar="TXT", help="also write it in the text format")
    add_map_options(info)
    info.set_defaults(handler="hrgl_bench.cli.map_handlers:map_command")
