"""``hrgl-bench export-scene``: write a map's MuJoCo scene as MJCF XML, for MuJoCo's viewer."""

from __future__ import annotations

import argparse

from hrgl_bench.cli.args import MAP_HELP, add_map_options


def add_arguments(export: argparse.ArgumentParser) -> None:
    export.description = (
        "Write a map's MuJoCo scene (the buildings as merged boxes, low buildings, no-fly volumes, landing pads, the "
        "target cells, the quadrotor and its cameras) as MJCF XML with its assets into DIR. Open it in MuJoCo's own "
        "viewer: python -m mujoco.viewer --mjcf DIR/hrgl_<map>.xml (needs a display), or load it with "
        "mujoco.MjModel.from_xml_path.")
    export.epilog = "example: hrgl-bench export-scene urban out/ && python -m mujoco.viewer --mjcf out/hrgl_urban.xml"
    export.add_argument("map", help=MAP_HELP)
    export.add_argument("dir", help="directory to write the XML (and any assets) into")
    add_map_options(export)
    export.set_defaults(handler="hrgl_bench.cli.export_scene_handlers:export_scene_command")
