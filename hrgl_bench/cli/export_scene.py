"""``hrgl-bench export-scene``: write a map's MuJoCo scene as MJCF XML, for MuJoCo's viewer."""

from __future__ import annotations

import argparse
import errno
from pathlib import Path

from hrgl_bench.cli.args import MAP_HELP, add_map_options, map_task
from hrgl_bench.envs.task_map import load_task_map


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
    export.set_defaults(handler=export_scene_command)


def export_scene_command(args: argparse.Namespace) -> int:
    # Imported here, not above: the scene builder loads MuJoCo and dm_control, which ``--help`` does not need.
    from hrgl_bench.envs.quadrotor.scene import export_scene

    target = Path(args.dir)
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "exists and is not a directory (export-scene writes a directory)",
                                 str(target))
    gmap = load_task_map(map_task(args, args.map))
    path = export_scene(gmap, args.dir)
    print(f"wrote {path}")
    print(f"open it with: python -m mujoco.viewer --mjcf {path}")
    return 0
