"""``hrgl-bench compare RUN_A RUN_B``: several runs' rows of one suite in one table and one plot.

Its arguments import nothing costly (``--help`` stays cheap); the handler, in :mod:`hrgl_bench.cli.compare_handlers`,
loads the analysis once they parsed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hrgl_bench.cli.args import comma_list


def add_arguments(compare: argparse.ArgumentParser) -> None:
    compare.description = (
        "Set the rows of two or more runs of the same suite in one table per suite (IQM over seeds with 95% "
        "stratified-bootstrap CIs: each cell is the one its run's own report prints) and one plot, and print the "
        "tables. Runs whose shared seeds ran on different tasks are refused (their final episodes differ).")
    compare.epilog = "example: hrgl-bench compare runs/urban-quick runs/urban-mine --labels ours,mine"
    compare.add_argument("runs", type=Path, nargs="+", metavar="RUN", help="two or more `hrgl-bench run` directories")
    compare.add_argument("--suite", type=comma_list("suite names"), default=None, metavar="NAMES",
                         help="compare only these suites (default: every suite all the runs have)")
    compare.add_argument("--labels", type=comma_list("labels"), default=None, metavar="A,B",
                         help="the runs' names in the table, one per RUN (default: the directories' names)")
    compare.add_argument("--out", type=Path, default=None, metavar="DIR",
                         help="where the tables and the plot go (default: runs/compare/<A>-vs-<B>)")
    compare.add_argument("--no-plots", dest="plots", action="store_false", help="skip the PNG plot")
    compare.set_defaults(handler="hrgl_bench.cli.compare_handlers:compare_command")
