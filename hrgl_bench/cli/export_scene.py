"""``hrgl-bench export-scene``: write a map's MuJoCo scene as MJCF XML, for MuJoCo's viewer."""

from __future__ import annotations

import argparse
import errno
from pathlib import Path

from hrgl_bench.cli.args import MAP_HELP, add_map_options, map_task
from hrgl_bench.envs.quadrotor.scene import export_scene
from hrgl_bench.envs.task_map import load_task_map


def add_arguments(export: argparse.ArgumentParser) -> None:
    export.add_argument("map", help=MAP_HELP)
    export.add_argument("dir", help="directory to write the XML (and any assets) into")
    add_map_options(export)
    export.set_defaults(handler=export_scene_command)


def export_scene_command(args: argparse.Namespace) -> int:
    target = Path(args.dir)
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "exists and is not a directory (export-scene writes a directory)",
                                 str(target))
    gmap = load_task_map(map_task(args, args.map))
    print(f"wrote {export_scene(gmap, args.dir)}")
    return 0
