"""``hrgl-bench bench sb3``: its handler apart from the other targets', because it imports the ``sb3`` extra (the
CLI turns a missing library into one line naming the extra)."""

from __future__ import annotations

import argparse

from hrgl_bench.bench.sb3 import format_adapter_rates, run_adapter_benchmark
from hrgl_bench.cli.bench_handlers import check_maps
from hrgl_bench.exit_codes import EXIT_OK


def run_sb3(args: argparse.Namespace) -> int:
    check_maps(args.maps)
    print(format_adapter_rates(run_adapter_benchmark(args.maps, args.sizes, args.seconds)))
    return EXIT_OK
