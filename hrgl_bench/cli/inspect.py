"""``hrgl-bench inspect``: summarise a rollout MCAP file."""

from __future__ import annotations

import argparse


def add_arguments(inspect: argparse.ArgumentParser) -> None:
    inspect.description = (
        "Summarise a rollout MCAP log (written by `render --mcap` or `transfer --mcap`): its topics and their "
        "message counts and schemas, the duration, and the episode's final metrics. A file cut short (a killed "
        "writer) is summarised as far as it can be read. Open the same file in Foxglove to see it.")
    inspect.epilog = "example: hrgl-bench inspect runs/urban-quick/transfer/mcap/urban_hrgl.mcap"
    inspect.add_argument("file", help="the .mcap file")
    inspect.set_defaults(handler="hrgl_bench.cli.inspect_handlers:inspect_command")
