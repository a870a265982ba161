"""What ``hrgl-bench map`` does (see :mod:`hrgl_bench.cli.map` for its arguments)."""

from __future__ import annotations

import argparse
import warnings

from hrgl_bench.cli.args import map_task
from hrgl_bench.envs.task_map import load_task_map
from hrgl_bench.maps.uavsim_png import MapImportWarning
from hrgl_bench.maps.validation import format_report
from hrgl_bench.storage import atomic_write_text


def map_command(args: argparse.Namespace) -> int:
    config = map_task(args, args.map)  # a bad map or option: one line and exit 2 (see main)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapImportWarning)  # the report below lists the same
        gmap = load_task_map(config)
    print(format_report(gmap, config.sensor_half_size, config.line_of_sight))
    if args.to_text:
        atomic_write_text(args.to_text, gmap.to_text())
        print(f"wrote {args.to_text}")
    return 0
