"""Several runs of one suite side by side: ``hrgl-bench compare RUN_A RUN_B``.

Each run's rows are the rows its own report has (:func:`~hrgl_bench.analysis.tables.build_table`: per method
and metric the interquartile mean over seeds with its 95% stratified-bootstrap interval), so a cell here is the
cell ``hrgl-bench report`` prints for that run; this module only sets them in one table and one figure per suite.

A seed's final episodes are drawn from the seed and the task alone (:func:`hrgl_bench.experiment.job.run_job`),
so two runs play the same final episodes for every seed they share, provided that seed ran on the same task and
the same number of final episodes in both. Runs whose tasks differ for a shared seed are refused, naming the
first difference: their rows would not be measured on the same ground. Different budgets (profiles) are
allowed, and said above the table, since comparing a method at two budgets is a reason to compare.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hrgl_bench.agents.registry import COLOURS
from hrgl_bench.analysis import plots
from hrgl_bench.analysis.plots import plt
from hrgl_bench.analysis.report import STATISTIC, markdown_table
from hrgl_bench.analysis.report import metric_cell as cell_text  # the report's own format: numbers read alike
from hrgl_bench.analysis.runs import RunResults, SuiteResults, load_run
from hrgl_bench.analysis.tables import MethodRow, Metric, build_table, separated_pairs
from hrgl_bench.storage import atomic_write_text, first_difference

RUN_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
"""One marker per run in the figure (the colour is the method's, as in every other figure)."""


class CompareError(ValueError):
    """Runs that cannot be compared: the message names the run, suite, seed or key."""


@dataclass(frozen=True)
class RunSide:
    """One run of the comparison: its label (the run column) and what was read from its directory."""

    label: str
    run: RunResults

    @property
    def profile(self) -> str:
        return str(self.run.manifest.get("profile", "?"))


@dataclass(frozen=True)
class ComparedRow:
    run: str
    """The run's label."""
    row: MethodRow


@dataclass(frozen=True)
class SuiteComparison:
    suite: str
    meta: dict[str, Any]
    """The first run's ``suite.json``."""
    metrics: list[Metric]
    sides: list[RunSide]
    rows: list[ComparedRow]
    budgets: dict[str, dict[str, Any]]
    """Per run label: its training env steps and final episodes per seed."""
    shared_seeds: list[int]
    """Seeds every run has: their final episodes are the same episodes in every run (when the budgets agree)."""


# --- reading and checking the runs ------------------------------------------------------------------------------


def run_labels(dirs: list[Path], labels: list[str] | None = None) -> list[str]:
    """The runs' labels: the given ones, else the directories' names (with their parent's where two share one)."""
    if labels is not None:
        if len(labels) != len(dirs):
            raise CompareError(f"--labels names {len(labels)} runs, but {len(dirs)} were given")
        if len(set(labels)) != len(labels):
            raise CompareError(f"--labels must be distinct, got {', '.join(labels)}")
        return list(labels)
    names = [Path(d).resolve().name for d in dirs]
    if len(set(names)) == len(names):
        return names
    names = [f"{Path(d).resolve().parent.name}/{Path(d).resolve().name}" for d in dirs]
    return names if len(set(names)) == len(names) else [f"run{i + 1}" for i in range(len(dirs))]


def compare_runs(dirs: list[Path], labels: list[str] | None = None,
                 suites: list[str] | None = None) -> list[SuiteComparison]:
    """The comparison of every suite the runs share (or of ``suites``); raises :class:`CompareError`."""
    if len(dirs) < 2:
        raise CompareError("compare needs at least two run directories")
    if len({Path(d).resolve() for d in dirs}) != len(dirs):
        raise CompareError("the same run directory is named twice")
    sides = [RunSide(label, load_run(Path(d))) for label, d in zip(run_labels(dirs, labels), dirs, strict=True)]
    shared = [name for name in sides[0].run.suites if all(name in s.run.suites for s in sides[1:])]
    if suites is not None:
        for name in suites:
            missing = [s.label for s in sides if name not in s.run.suites]
            if missing:
                raise CompareError(f"suite '{name}' is not in run {missing[0]} (suites there: "
                                   f"{', '.join(_run(sides, missing[0]).suites) or 'none'})")
        shared = [name for name in shared if name in suites]
    if not shared:
        found = "; ".join(f"{s.label}: {', '.join(s.run.suites) or 'none'}" for s in sides)
        raise CompareError(f"the runs share no suite ({found})")
    return [_compare_suite(name, sides) for name in shared]


def _run(sides: list[RunSide], label: str) -> RunResults:
    return next(s.run for s in sides if s.label == label)


def _seed_tasks(suite: SuiteResults) -> dict[int, Any]:
    """Per seed, the task (and evaluation task) its jobs ran on: every method of a seed shares them."""
    tasks: dict[int, Any] = {}
    for job in suite.jobs:
        spec = job.config["job"]
        tasks.setdefault(job.seed, {"task": spec.get("task"), "eval_task": spec.get("eval_task")})
    return tasks


def _check_same_ground(name: str, sides: list[RunSide]) -> list[int]:
    """The seeds every run has, after checking that each ran on the same task in every run."""
    first = sides[0]
    base_meta, base_tasks = first.run.suites[name].meta, _seed_tasks(first.run.suites[name])
    shared = set(base_tasks)
    for side in sides[1:]:
        suite = side.run.suites[name]
        if float(suite.meta["milestone"]) != float(base_meta["milestone"]):
            raise CompareError(f"suite '{name}': milestone {base_meta['milestone']} in {first.label}, "
                               f"{suite.meta['milestone']} in {side.label}; the tables' columns differ")
        tasks = _seed_tasks(suite)
        for seed in sorted(set(tasks) & set(base_tasks)):
            if tasks[seed] != base_tasks[seed]:
                difference = first_difference(base_tasks[seed], tasks[seed]).replace(
                    "in the directory", f"in {first.label}").replace(" now", f" in {side.label}")
                raise CompareError(f"suite '{name}', seed {seed}: the runs {first.label} and {side.label} ran on "
                                   f"different tasks ({difference}), so their final episodes differ; compare runs "
                                   "of the same suite file")
        shared &= set(tasks)
    return sorted(shared)


def _budget(suite: SuiteResults) -> dict[str, Any]:
    if not suite.jobs:
        return {}
    job = suite.jobs[0].config["job"]
    return {"total_env_steps": job["train"]["total_env_steps"], "final_episodes": job["final_episodes"]}


def _compare_suite(name: str, sides: list[RunSide]) -> SuiteComparison:
    shared_seeds = _check_same_ground(name, sides)
    tables = {s.label: build_table(s.run.suites[name], s.profile) for s in sides}
    # Rows grouped by method, in the order the first run that has the method lists it; each run's row beside.
    order: list[str] = []
    for table in tables.values():
        order += [r.name for r in table.rows if r.name not in order]
    rows = [ComparedRow(side.label, row) for method in order for side in sides
            for row in tables[side.label].rows if row.name == method]
    first = tables[sides[0].label]
    return SuiteComparison(name, sides[0].run.suites[name].meta, first.metrics, sides, rows,
                           {s.label: _budget(s.run.suites[name]) for s in sides}, shared_seeds)


# --- the table ----------------------------------------------------------------------------------------------------


def _runs_line(c: SuiteComparison) -> str:
    parts = []
    for side in c.sides:
        budget = c.budgets[side.label]
        commit = side.run.manifest.get("git_commit")
        parts.append(f"`{side.label}` = {side.run.out} (profile `{side.profile}`: "
                     f"{budget.get('total_env_steps', '?')} training env steps per learned job, "
                     f"{budget.get('final_episodes', '?')} final episodes per seed"
                     f"{f'; commit {commit[:10]}' if commit else ''})")
    return "Runs: " + "; ".join(parts) + "."


def _pairing_line(c: SuiteComparison) -> str:
    if not c.shared_seeds:
        return "The runs share no seed: their rows are measured on different final episodes."
    episodes = {b.get("final_episodes") for b in c.budgets.values()}
    seeds = ", ".join(map(str, c.shared_seeds))
    if len(episodes) > 1:
        return (f"Seeds {seeds} ran in every run on the same task, but with different numbers of final episodes, so "
                "the episodes are not the same ones.")
    return (f"Seeds {seeds} ran in every run on the same task: each such seed's final episodes are the same episodes "
            "in every run (paired).")


def _labelled(row: ComparedRow) -> MethodRow:
    return replace(row.row, label=f"{row.row.label} ({row.run})")


def comparison_markdown(c: SuiteComparison) -> str:
    meta = c.meta
    title = f"### {c.suite}: {meta.get('description') or c.suite}: {' vs '.join(s.label for s in c.sides)}"
    header = ["Method", "Run", "Seeds", *(m.title for m in c.metrics)]
    cells = [[r.row.label, r.run, str(len(r.row.seeds)), *(cell_text(m, r.row.metrics[m.key]) for m in c.metrics)]
             for r in c.rows]
    lines = [title, "", _runs_line(c), "", *markdown_table(header, cells), "",
             f"Each cell: {STATISTIC} (its run's own report); a seed's value is the mean over its final-evaluation "
             f"episodes. Steps to {float(meta['milestone']):.0%}: a miss counts as the max steps "
             f"({meta['max_steps']}).", _pairing_line(c)]
    pairs = separated_pairs([_labelled(r) for r in c.rows])
    claims = "; ".join(f"{a} > {', '.join(below)}" for a, below in pairs) or "none"
    lines.append(f"Final coverage, orderings the 95% intervals separate: {claims}.")
    return "\n".join(lines) + "\n"


def comparison_csv(c: SuiteComparison) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    keys = [m.key for m in c.metrics]
    header = ["suite", "run", "run_dir", "profile", "method", "label", "base", "role", "seeds"]
    for key in keys:
        header += [f"{key}_iqm", f"{key}_ci_low", f"{key}_ci_high", f"{key}_mean"]
    writer.writerow(header)
    sides = {s.label: s for s in c.sides}
    for r in c.rows:
        side = sides[r.run]
        values: list[Any] = [c.suite, r.run, str(side.run.out), side.profile, r.row.name, r.row.label, r.row.base,
                             r.row.role, len(r.row.seeds)]
        for key in keys:
            s = r.row.metrics[key]
            values += [s.interval.point, s.interval.low, s.interval.high, s.mean]
        writer.writerow(values)
    return buffer.getvalue()


# --- the figure ---------------------------------------------------------------------------------------------------


def _colour_of(c: SuiteComparison, row: ComparedRow, index: int) -> str:
    for side in c.sides:
        for m in side.run.suites[c.suite].meta["methods"]:
            if m["name"] == row.row.name and (m.get("colour") or COLOURS.get(m["base"])):
                return m.get("colour") or COLOURS[m["base"]]
    return f"C{index % 10}"


def plot_comparison(c: SuiteComparison, path: Path) -> Path:
    """Final coverage and steps to the milestone of every row, IQM with its 95% interval: one marker per run."""

    rows = [r for r in c.rows if r.row.seeds]
    panels = [m for m in c.metrics if m.key == "coverage"] + [m for m in c.metrics if m.key.startswith("steps_to")]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 0.45 * len(rows) + 1.6), squeeze=False)
    markers = {s.label: RUN_MARKERS[i % len(RUN_MARKERS)] for i, s in enumerate(c.sides)}
    ys = list(range(len(rows)))[::-1]
    for column, (ax, metric) in enumerate(zip(axes[0], panels, strict=True)):
        for index, (y, row) in enumerate(zip(ys, rows, strict=True)):
            i = row.row.metrics[metric.key].interval
            if math.isnan(i.point):
                continue
            ax.errorbar([i.point], [y], xerr=[[i.point - i.low], [i.high - i.point]], fmt=markers[row.run],
                        color=_colour_of(c, row, index), capsize=4, markersize=7)
        ax.set_yticks(ys, [f"{r.row.label} ({r.run})" for r in rows] if column == 0 else [], fontsize=8)
        ax.set_xlabel(f"{metric.curve_title} (IQM, 95% CI)")
        if metric.percent:
            ax.set_xlim(-0.02, 1.02)
            ax.xaxis.set_major_formatter(plots.matplotlib.ticker.PercentFormatter(1.0))
        ax.grid(alpha=0.3, axis="x")
    handles = [plt.Line2D([], [], color="black", marker=markers[s.label], linestyle="", label=s.label) for s in c.sides]
    axes[0][-1].legend(handles=handles, title="run", fontsize=8, loc="best")
    fig.suptitle(f"{c.suite}: {' vs '.join(s.label for s in c.sides)}", fontsize=10)
    return plots.save_figure(fig, path)


# --- writing ------------------------------------------------------------------------------------------------------


def write_comparison(comparisons: list[SuiteComparison], out: Path, plots: bool = True) -> list[Path]:
    """``<suite>.md``, ``<suite>.csv`` (and ``<suite>.png``) per suite, and ``compare.md`` with every table."""
    out = Path(out)
    files = []
    for c in comparisons:
        files.append(atomic_write_text(out / f"{c.suite}.md", comparison_markdown(c)))
        files.append(atomic_write_text(out / f"{c.suite}.csv", comparison_csv(c)))
        if plots:
            files.append(plot_comparison(c, out / f"{c.suite}.png"))
    files.append(atomic_write_text(out / "compare.md", "\n".join(comparison_markdown(c) for c in comparisons)))
    return files


def default_out(labels: list[str]) -> Path:
    """``runs/compare/<A>-vs-<B>``: beside the runs, never inside one (a run directory is the run's own)."""
    return Path("runs") / "compare" / "-vs-".join(label.replace("/", "_") for label in labels)
