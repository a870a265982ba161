"""``hrgl-bench demo``: roll out a reference policy on a map, print coverage and write a picture."""

from __future__ import annotations

import argparse

from hrgl_bench.agents.registry import REFERENCE_POLICIES
from hrgl_bench.cli.args import MAP_HELP, add_map_options, non_negative_int


def add_arguments(demo: argparse.ArgumentParser) -> None:
    demo.description = (
        "Fly one episode of a classical reference policy (no training, a second or two) on a map, print its "
        "coverage, landing, steps and milestone steps, and write a picture of the map with the trajectory.")
    demo.epilog = "examples: hrgl-bench demo; hrgl-bench demo --map mahan --policy boustrophedon --out mahan.png"
    demo.add_argument("--map", default="urban", help=MAP_HELP + " (default: urban)")
    demo.add_argument("--policy", default=REFERENCE_POLICIES[0],
                      help=f"{', '.join(REFERENCE_POLICIES)} (default: {REFERENCE_POLICIES[0]})")
    demo.add_argument("--seed", type=non_negative_int, default=0, help="episode seed (default: 0)")
    demo.add_argument("--out", default=None, help="PNG to write (default: demo-output/<map name>.png)")
    add_map_options(demo)
    demo.set_defaults(handler="hrgl_bench.cli.demo_handlers:demo_command")
