"""What ``hrgl-bench compare`` does (its arguments: :mod:`hrgl_bench.cli.compare`)."""

from __future__ import annotations

import argparse
import sys

from hrgl_bench.analysis.compare import compare_runs, comparison_markdown, default_out, write_comparison
from hrgl_bench.exit_codes import EXIT_OK


def compare_command(args: argparse.Namespace) -> int:
    comparisons = compare_runs(list(args.runs), list(args.labels) if args.labels else None,
                               list(args.suite) if args.suite else None)
    out = args.out or default_out([side.label for side in comparisons[0].sides])
    files = write_comparison(comparisons, out, plots=args.plots)
    for comparison in comparisons:
        print(comparison_markdown(comparison))
    print(f"hrgl-bench compare: wrote {len(files)} files under {out}", file=sys.stderr)
    return EXIT_OK
