"""What ``run``, ``report``, ``list`` and ``eval`` do (see :mod:`hrgl_bench.cli.runner` for their arguments)."""

from __future__ import annotations

import argparse
import sys

from hrgl_bench.analysis.report import table_markdown, write_report
from hrgl_bench.exit_codes import EXIT_OK, EXIT_OUTPUT, EXIT_USAGE
from hrgl_bench.experiment.job import CheckpointLayoutError
from hrgl_bench.runner import results as res
from hrgl_bench.runner.catalog import evaluate_checkpoint, list_everything
from hrgl_bench.runner.run import RunOptions, run_benchmark
from hrgl_bench.runner.suites import SuiteError, UnknownNameError, find_suite, load_suite
from hrgl_bench.transfer.cli import unused_run_transfer_options
from hrgl_bench.transfer.cli_handlers import run_after_benchmark


def run(args: argparse.Namespace) -> int:
    unused = unused_run_transfer_options(args)
    if unused:
        print(f"hrgl-bench run: {', '.join(unused)} {'is' if len(unused) == 1 else 'are'} read only by the transfer "
              "after the run; add --transfer (--video for --transfer-mcap), or leave "
              f"{'it' if len(unused) == 1 else 'them'} out", file=sys.stderr)
        return EXIT_USAGE
    options = RunOptions(suites=args.suite, methods=args.methods, seeds=args.seeds, profile=args.profile,
                         workers=args.workers, out=args.run, resume=args.resume, executor=args.executor,
                         quiet=args.quiet, threads=args.threads, device=args.device, plots=args.plots,
                         extra_methods=tuple(args.extra_methods or ()))
    code = run_benchmark(options)
    if code != EXIT_OK or not (args.transfer or args.video):
        return code
    # The transfer evaluation and videos read the finished run directory, as `hrgl-bench transfer` would.
    return run_after_benchmark(args)


def report(args: argparse.Namespace) -> int:
    try:
        written = write_report(args.dir, plots=args.plots)
    except FileNotFoundError as exc:
        print(f"hrgl-bench report: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (res.IncompatibleRunError, res.OutputError) as exc:
        print(f"hrgl-bench report: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    tables = [t for t in written.tables if args.suite is None or t.suite in args.suite]
    if args.suite:
        missing = sorted(set(args.suite) - {t.suite for t in tables})
        if missing:
            print(f"hrgl-bench report: no suite {', '.join(missing)} in {args.dir} (it has: "
                  f"{', '.join(t.suite for t in written.tables)})", file=sys.stderr)
            return EXIT_USAGE
    for table in tables:
        print(table_markdown(table))
    print(f"hrgl-bench report: wrote {len(written.files)} files under {args.dir}", file=sys.stderr)
    return EXIT_OK


def listing(args: argparse.Namespace) -> int:
    return list_everything(sys.stdout)


def evaluate(args: argparse.Namespace) -> int:
    try:
        suite = load_suite(find_suite(args.suite))
        evaluate_checkpoint(args.checkpoint, suite, args.episodes, args.seed, sys.stdout, args.json, args.method,
                            progress=sys.stderr)
    except (SuiteError, UnknownNameError, CheckpointLayoutError, FileNotFoundError, ValueError) as exc:
        print(f"hrgl-bench eval: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK
