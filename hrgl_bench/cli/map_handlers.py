"""What ``hrgl-bench map`` does (see :mod:`hrgl_bench.cli.map` for its arguments)."""

from __future__ import annotations

import argparse
import warnings

from hrgl_bench.cli.args import map_task
from hrgl_bench.envs.registration import OWN_MAP_ID
from hrgl_bench.envs.task_map import load_task_map
from hrgl_bench.maps.shipped import SHIPPED_MAPS, preset_for_size
from hrgl_bench.maps.uavsim_png import MapImportWarning
from hrgl_bench.maps.validation import format_report
from hrgl_bench.storage import atomic_write_text


def map_command(args: argparse.Namespace) -> int:
    config = map_task(args, args.map)  # a bad map or option: one line and exit 2 (see main)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapImportWarning)  # the report below lists the same
        gmap = load_task_map(config)
    print(format_report(gmap, config.sensor_half_size, config.line_of_sight))
    if str(config.map).lower() not in SHIPPED_MAPS:
        print(f"  as a map of its own (gym.make('{OWN_MAP_ID}', map=...)): {preset_for_size(gmap.shape).describe()}")
    if args.to_text:
        atomic_write_text(args.to_text, gmap.to_text())
        print(f"wrote {args.to_text}")
    return 0
