"""The runner's subcommands of ``hrgl-bench``: run, report, list and eval (argument parsers and handlers)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hrgl_bench.agents.dqn.learner import DEVICES
from hrgl_bench.runner.profiles import DEFAULT_PROFILE, PROFILES
from hrgl_bench.runner.run import EXIT_OK, EXIT_OUTPUT, EXIT_USAGE, RunOptions, run_benchmark

Subparsers = argparse._SubParsersAction


def _names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected comma-separated names")
    return names


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text}")
    return value


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return value


def add_run_parser(sub: Subparsers) -> None:
    run = sub.add_parser(
        "run", help="train and evaluate every method of some suites over seeds, then print the tables",
        description="Train and evaluate each (suite, method, seed) job, write one directory per job, then print "
                    "per-suite tables (final coverage, milestone arrival rate, steps to milestone; IQM over seeds "
                    "with 95% stratified-bootstrap CIs) and write them with learning curves and plots. Exit "
                    "status: 0 all jobs complete, 1 a job failed, 2 bad input or incompatible output directory, "
                    "3 output not writable, 130 interrupted.",
        epilog="example: hrgl-bench run --suite urban,mahan --profile quick --workers 2")
    run.add_argument("--suite", required=True, type=_names, metavar="NAMES",
                     help="comma-separated suite names from suites/ (see `hrgl-bench list`) or .toml paths")
    run.add_argument("--methods", type=_names, default=None, metavar="NAMES",
                     help="run only these methods of the suites (default: all of each suite)")
    run.add_argument("--seeds", type=_positive, default=None, metavar="N",
                     help="the first N seeds of each suite, continued with the next integers past its list "
                          "(default: the suite's seeds)")
    run.add_argument("--profile", choices=list(PROFILES), default=DEFAULT_PROFILE,
                     help="training budget: " + "; ".join(f"{p.name}: {p.length}" for p in PROFILES.values())
                          + " (default: %(default)s)")
    run.add_argument("--workers", type=_non_negative, default=2, metavar="N",
                     help="parallel jobs: local worker processes, or the CPUs of a local Ray instance; 0 runs "
                          "jobs one by one in this process (default: %(default)s)")
    run.add_argument("--threads", type=_positive, default=1, metavar="N",
                     help="torch threads per job (default: %(default)s, single-threaded jobs)")
    run.add_argument("--device", choices=list(DEVICES), default="auto",
                     help="torch device of the learners: auto uses a CUDA GPU where torch sees one (default: "
                          "%(default)s)")
    run.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="output directory (default: runs/<suites>-<profile>)")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out: complete jobs are kept, partial, corrupt or failed ones rerun")
    run.add_argument("--executor", choices=["local", "ray"], default="local",
                     help="local process pool, or Ray: joins the cluster in RAY_ADDRESS, else starts a local "
                          "instance; --out must be visible to every node (default: %(default)s)")
    run.add_argument("--quiet", action="store_true",
                     help="plain log lines instead of the live progress display (also used when stderr is not a "
                          "terminal)")
    run.add_argument("--no-plots", dest="plots", action="store_false",
                     help="write the tables but skip the PNG plots")
    from hrgl_bench.transfer import add_run_transfer_arguments

    add_run_transfer_arguments(run)
    run.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    options = RunOptions(suites=args.suite, methods=args.methods, seeds=args.seeds, profile=args.profile,
                         workers=args.workers, out=args.out, resume=args.resume, executor=args.executor,
                         quiet=args.quiet, threads=args.threads, device=args.device, plots=args.plots)
    code = run_benchmark(options)
    if code != EXIT_OK or not (args.transfer or args.video):
        return code
    # The transfer evaluation and videos read the finished run directory, as `hrgl-bench transfer` would.
    from hrgl_bench.transfer import run_after_benchmark

    return run_after_benchmark(args)


def add_report_parser(sub: Subparsers) -> None:
    report = sub.add_parser("report", help="rebuild and print the tables and plots of a run directory",
                            description="Rebuild the tables (Markdown, CSV, JSON) and plots of a run directory "
                                        "from its complete jobs, and print the tables.")
    report.add_argument("dir", type=Path, metavar="DIR", help="a directory written by `hrgl-bench run`")
    report.add_argument("--suite", type=_names, default=None, metavar="NAMES",
                        help="print only these suites (default: all in DIR)")
    report.add_argument("--no-plots", dest="plots", action="store_false", help="skip the PNG plots")
    report.set_defaults(handler=_report)


def _report(args: argparse.Namespace) -> int:
    from hrgl_bench.analysis.report import table_markdown, write_report
    from hrgl_bench.runner import results as res

    try:
        report = write_report(args.dir, plots=args.plots)
    except FileNotFoundError as exc:
        print(f"hrgl-bench report: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (res.IncompatibleRunError, res.OutputError) as exc:
        print(f"hrgl-bench report: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    tables = [t for t in report.tables if args.suite is None or t.suite in args.suite]
    if args.suite:
        missing = sorted(set(args.suite) - {t.suite for t in tables})
        if missing:
            print(f"hrgl-bench report: no suite {', '.join(missing)} in {args.dir} (it has: "
                  f"{', '.join(t.suite for t in report.tables)})", file=sys.stderr)
            return EXIT_USAGE
    for table in tables:
        print(table_markdown(table))
    print(f"hrgl-bench report: wrote {len(report.files)} files under {args.dir}", file=sys.stderr)
    return EXIT_OK


def add_list_parser(sub: Subparsers) -> None:
    listing = sub.add_parser("list", help="list the suites, methods and profiles",
                             description="List the suites found in suites/ (or $HRGL_BENCH_SUITES), the method "
                                         "families and the run profiles.")
    listing.set_defaults(handler=_list)


def _list(args: argparse.Namespace) -> int:
    from hrgl_bench.runner.catalog import list_everything

    return list_everything(sys.stdout)


def add_eval_parser(sub: Subparsers) -> None:
    ev = sub.add_parser("eval", help="evaluate a saved agent (a job's checkpoint.pt) on a suite's task",
                        description="Play greedy episodes of a saved agent on a suite's evaluation task(s) and "
                                    "print coverage, landing and the milestone metrics. The checkpoint must fit "
                                    "the task's map size and observation layout.")
    ev.add_argument("checkpoint", type=Path, metavar="CHECKPOINT", help="a checkpoint.pt from a job directory")
    ev.add_argument("--suite", required=True, metavar="NAME", help="suite whose task to evaluate on")
    ev.add_argument("--episodes", type=_positive, default=50, metavar="N", help="episodes (default: %(default)s)")
    ev.add_argument("--seed", type=int, default=50_000, metavar="S",
                    help="seed of the evaluation episodes (default: %(default)s)")
    ev.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the metrics as JSON")
    ev.set_defaults(handler=_eval)


def _eval(args: argparse.Namespace) -> int:
    from hrgl_bench.experiment.job import CheckpointLayoutError
    from hrgl_bench.runner.catalog import evaluate_checkpoint
    from hrgl_bench.runner.suites import SuiteError, UnknownNameError, find_suite, load_suite

    try:
        suite = load_suite(find_suite(args.suite))
        evaluate_checkpoint(args.checkpoint, suite, args.episodes, args.seed, sys.stdout, args.json)
    except (SuiteError, UnknownNameError, CheckpointLayoutError, FileNotFoundError, ValueError) as exc:
        print(f"hrgl-bench eval: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK


RUNNER_COMMANDS = (add_run_parser, add_report_parser, add_list_parser, add_eval_parser)
