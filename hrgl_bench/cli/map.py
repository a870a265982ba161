"""``hrgl-bench map``: load and validate a map (e.g. a uavSim PNG) and print what it holds (its arguments; the
handler, which writes through :mod:`hrgl_bench.storage` and so imports torch, is in
:mod:`hrgl_bench.cli.map_handlers`)."""

from __future__ import annotations

import argparse

from hrgl_bench.cli.args import MAP_HELP, add_map_options


def add_arguments(info: argparse.ArgumentParser) -> None:
    info.description = (
        "Load and validate a map (a shipped name, a .txt map, a uavSim .png or a generated:HxW:seed=S spec) the way "
        "every env and suite does, and print its cell counts, the reachable area and what an import dropped; a bad "
        "map is one line naming the file and the row and column (or pixel). --to-text writes it as a text map.")
    info.epilog = "examples: hrgl-bench map urban; hrgl-bench map docs/maps/uavsim_city32.png --to-text city32.txt"
    info.add_argument("map", help=MAP_HELP)
    info.add_argument("--to-text", default=None, metavar="TXT", help="also write it in the text format")
    add_map_options(info)
    info.set_defaults(handler="hrgl_bench.cli.map_handlers:map_command")
