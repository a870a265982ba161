"""What ``hrgl-bench export-scene`` does (its arguments: :mod:`hrgl_bench.cli.export_scene`)."""

from __future__ import annotations

import argparse
import errno
from pathlib import Path

from hrgl_bench.cli.args import map_task
from hrgl_bench.envs.quadrotor.scene import export_scene
from hrgl_bench.envs.task_map import load_task_map


def export_scene_command(args: argparse.Namespace) -> int:
    target = Path(args.dir)
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "exists and is not a directory (export-scene writes a directory)",
                                 str(target))
    gmap = load_task_map(map_task(args, args.map))
    path = export_scene(gmap, args.dir)
    print(f"wrote {path}")
    print(f"open it with: python -m mujoco.viewer --mjcf {path}")
    return 0
