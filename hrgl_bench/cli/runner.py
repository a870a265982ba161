"""The runner's commands: ``run``, ``report``, ``list`` and ``eval`` (their arguments; the handlers, which need
torch, are in :mod:`hrgl_bench.cli.runner_handlers`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hrgl_bench.cli.args import comma_list, non_negative_int, positive_int
from hrgl_bench.runner.profiles import DEFAULT_PROFILE, PROFILES
from hrgl_bench.seeding import EVAL_SEED_BASE
from hrgl_bench.transfer.cli import add_run_transfer_arguments

HANDLERS = "hrgl_bench.cli.runner_handlers"
names = comma_list("names")


def add_run(run: argparse.ArgumentParser) -> None:
    run.description = (
        "Train and evaluate each (suite, method, seed) job, write one directory per job, then print per-suite "
        "tables (final coverage, milestone arrival rate, steps to milestone; IQM over seeds with 95% "
        "stratified-bootstrap CIs) and write them with learning curves and plots. Exit status: 0 all jobs "
        "complete, 1 a job failed, 2 bad input or incompatible output directory, 3 output not writable, 130 "
        "interrupted.")
    run.epilog = ("examples: hrgl-bench run --suite urban,mahan --profile quick --workers 2; "
                  "hrgl-bench run --suite urban --profile smoke --method examples/nearest_target.py:NearestTarget")
    run.add_argument("--suite", required=True, type=names, metavar="NAMES",
                     help="comma-separated suite names from suites/ (see `hrgl-bench list`) or .toml paths")
    run.add_argument("--methods", type=names, default=None, metavar="NAMES",
                     help="run only these methods of the suites (default: all of each suite)")
    run.add_argument("--method", action="append", default=None, metavar="[NAME=]CLASS", dest="extra_methods",
                     help="also run your own method, a class outside the package, in every suite, beside the suite's "
                          "methods and scored like them: FILE.py:CLASS, MODULE:CLASS or a hrgl_bench.methods entry "
                          "point; NAME (its row) defaults to the class's name attribute. Repeatable. What the class "
                          "implements: README 'Your own method', hrgl_bench/agents/external.py")
    run.add_argument("--seeds", type=positive_int, default=None, metavar="N",
                     help="the first N seeds of each suite, continued with the next integers past its list "
                          "(default: the suite's seeds)")
    run.add_argument("--profile", choices=list(PROFILES), default=DEFAULT_PROFILE,
                     help="training budget: " + "; ".join(f"{p.name}: {p.length}" for p in PROFILES.values())
                          + " (default: %(default)s)")
    run.add_argument("--workers", type=non_negative_int, default=2, metavar="N",
                     help="parallel jobs: local worker processes, or the CPUs of a local Ray instance; 0 runs "
                          "jobs one by one in this process (default: %(default)s)")
    run.add_argument("--threads", type=positive_int, default=1, metavar="N",
                     help="torch threads per job (default: %(default)s, single-threaded jobs)")
    # Checked by the runner before any job starts (a choices= list would import torch's module for --help).
    run.add_argument("--device", default="auto", metavar="DEVICE",
                     help="torch device of the learners: auto, cpu or cuda; auto uses a CUDA GPU where torch sees "
                          "one (default: %(default)s)")
    run.add_argument("--run", "--out", dest="run", type=Path, default=None, metavar="DIR",
                     help="the run directory it writes (default: runs/<suites>-<profile>); --out: the former name, "
                          "still accepted")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --run: complete jobs are kept, partial, corrupt or failed ones rerun")
    run.add_argument("--executor", choices=["local", "ray"], default="local",
                     help="local process pool, or Ray: joins the cluster in RAY_ADDRESS, else starts a local "
                          "instance; --run must be visible to every node (default: %(default)s)")
    run.add_argument("--quiet", action="store_true",
                     help="plain log lines instead of the live progress display (also used when stderr is not a "
                          "terminal)")
    run.add_argument("--no-plots", dest="plots", action="store_false",
                     help="write the tables but skip the PNG plots")
    add_run_transfer_arguments(run)
    run.set_defaults(handler=f"{HANDLERS}:run")


def add_report(report: argparse.ArgumentParser) -> None:
    report.description = ("Rebuild the tables (Markdown, CSV, JSON) and plots of a run directory from its complete "
                          "jobs, and print the tables.")
    report.add_argument("dir", type=Path, metavar="DIR", help="a directory written by `hrgl-bench run`")
    report.add_argument("--suite", type=names, default=None, metavar="NAMES",
                        help="print only these suites (default: all in DIR)")
    report.add_argument("--no-plots", dest="plots", action="store_false", help="skip the PNG plots")
    report.set_defaults(handler=f"{HANDLERS}:report")


def add_list(listing: argparse.ArgumentParser) -> None:
    listing.description = ("List the suites found in suites/ (or $HRGL_BENCH_SUITES), the method families and the "
                           "run profiles.")
    listing.set_defaults(handler=f"{HANDLERS}:listing")


def add_eval(ev: argparse.ArgumentParser) -> None:
    ev.description = ("Play greedy episodes of a saved agent on a suite's evaluation task(s) and print coverage, "
                      "landing and the milestone metrics. The checkpoint must fit the task's map size and "
                      "observation layout. With --method, your own class: one that does not learn needs no "
                      "checkpoint; a learner's checkpoint (from its job directory) loads only with --method naming "
                      "its class, since a checkpoint never imports code by itself.")
    ev.epilog = ("examples: hrgl-bench eval runs/urban-quick/urban/hrgl/seed0/checkpoint.pt --suite urban; "
                 "hrgl-bench eval --method examples/nearest_target.py:NearestTarget --suite urban")
    ev.add_argument("checkpoint", type=Path, nargs="?", default=None, metavar="CHECKPOINT",
                    help="a checkpoint.pt from a job directory (not needed for a --method that does not learn)")
    ev.add_argument("--method", default=None, metavar="CLASS",
                    help="your own method: FILE.py:CLASS, MODULE:CLASS or a hrgl_bench.methods entry point")
    ev.add_argument("--suite", required=True, metavar="NAME", help="suite whose task to evaluate on")
    ev.add_argument("--episodes", type=positive_int, default=50, metavar="N", help="episodes (default: %(default)s)")
    ev.add_argument("--seed", type=int, default=EVAL_SEED_BASE, metavar="S",
                    help="seed of the evaluation episodes (default: %(default)s)")
    ev.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the metrics as JSON")
    ev.set_defaults(handler=f"{HANDLERS}:evaluate")
