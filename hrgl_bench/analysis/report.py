"""Per-suite tables (the paper's Tables 1 and 2) from a run directory: Markdown, CSV and JSON.

For every method: final coverage rate, arrival rate at the suite's milestone and mean steps to it, each
as the interquartile mean over seeds with its 95% stratified-bootstrap confidence interval
(:mod:`hrgl_bench.analysis.stats`). A seed's score is the mean over its final-evaluation episodes; an
episode that never reaches the milestone counts as the suite's max steps. The hierarchical methods come
first, then the reference rows (flat DDQN, greedy, boustrophedon, random); the better of greedy and
boustrophedon is marked as the reference ceiling. A line quotes the paper's own numbers where it has them.

Tables are built only from what is on disk, so ``hrgl-bench report DIR`` gives the same tables as the run
that wrote DIR, from any machine.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrgl_bench.analysis.plots import plot_suite
from hrgl_bench.analysis.runs import load_run
from hrgl_bench.analysis.tables import (
    MIN_TRIMMED_RUNS,
    DiagnosticsTable,
    MethodRow,
    Metric,
    MetricSummary,
    SuiteTable,
    build_tables,
    separated_pairs,
)
from hrgl_bench.storage import atomic_write_json, atomic_write_text, write_or_raise

REPORT_DIR = "report"
STATISTIC = "interquartile mean over seeds, 95% stratified-bootstrap percentile CI"
"""The statistic of every table (the suites' and the transfer's), as their JSON names it."""
PLOTS_DIR = "plots"


# --- Markdown -------------------------------------------------------------------------------------------------


def markdown_table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A GitHub Markdown table's lines: the header, its rule, one line per row (the suite and transfer tables)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines.extend("| " + " | ".join(cells) + " |" for cells in rows)
    return lines


def metric_cell(metric: Metric, summary: MetricSummary) -> str:
    i = summary.interval
    if i.n == 0 or math.isnan(i.point):
        return "n/a"
    if metric.percent:
        return f"{i.point:.1%} [{100 * i.low:.1f}, {100 * i.high:.1f}]"
    return f"{i.point:.1f} [{i.low:.1f}, {i.high:.1f}]"


def _row_label(row: MethodRow) -> str:
    return f"{row.label} (reference ceiling)" if row.ceiling else row.label


def paper_line(meta: dict[str, Any]) -> str:
    paper = meta.get("paper")
    if not paper:
        figures = f"; see its {meta['figures']}" if meta.get("figures") else ""
        return f"Paper: no published numbers for this suite{figures}."
    milestone = float(meta["milestone"])
    labels = {m["name"]: m["label"] for m in meta["methods"]}
    parts = []
    for name, figs in paper["figures"].items():
        items = []
        if figs.get("coverage") is not None:
            items.append(f"{figs['coverage']:.1%} final coverage")
        if figs.get("arrival") is not None:
            items.append(f"{figs['arrival']:.1%} arrival at {milestone:.0%}")
        if figs.get("steps") is not None:
            items.append(f"{figs['steps']:g} steps to {milestone:.0%}")
        parts.append(f"{labels.get(name, name)} {', '.join(items)}")
    return f"Paper ({paper['source']}): " + "; ".join(parts) + "."


def separation_line(table: SuiteTable, key: str = "coverage") -> str:
    """What the intervals of final coverage separate, in words, and which rows they leave unordered."""
    pairs = separated_pairs(table.rows, key)
    labelled = [r for r in table.rows if r.seeds]
    ordered = {(a, b) for a, below in pairs for b in below}
    tied = [r.label for r in labelled
            if any((r.label, o.label) not in ordered and (o.label, r.label) not in ordered
                   for o in labelled if o is not r)]
    claims = "; ".join(f"{a} > {', '.join(below)}" for a, below in pairs) or "none"
    line = f"Final coverage, orderings the 95% intervals separate: {claims}."
    if tied:
        line += f" Not separated from at least one other row: {', '.join(tied)}."
    return line


def table_markdown(table: SuiteTable) -> str:
    meta = table.meta
    title = f"### {table.suite}: {meta.get('description') or table.suite}"
    if meta.get("figures"):
        title += f" ({meta['figures']})"
    seeds = sorted({len(r.seeds) for r in table.rows if r.seeds})
    budget = table.budget
    lines = [title, "",
             f"Profile `{table.profile}`: {budget.get('total_env_steps', '?')} training env steps per learned job, "
             f"{budget.get('final_episodes', '?')} final-evaluation episodes per seed, "
             f"{'/'.join(map(str, seeds)) or 0} seed{'' if seeds == [1] else 's'} per method.", ""]
    if budget.get("pretrained_low_steps"):
        lines += [f"The hierarchical methods start from one goal-reaching low level pretrained for "
                  f"{budget['pretrained_low_steps']} env steps on random subgoals (shared by every hierarchical "
                  "method and seed of the run; not counted in the training steps above).", ""]
    header = ["Method", "Seeds", *(m.title for m in table.metrics)]
    lines += markdown_table(header, [[_row_label(row), str(len(row.seeds)),
                                      *(metric_cell(m, row.metrics[m.key]) for m in table.metrics)]
                                     for row in table.rows])
    milestone = table.milestone
    ceiling = (" The reference ceiling is the better of greedy and boustrophedon by final coverage."
               if any(r.ceiling for r in table.rows) else "")
    lines += ["",
              f"Each cell: interquartile mean over seeds [95% stratified-bootstrap CI]; a seed's value is the mean "
              f"over its final-evaluation episodes. Steps to {milestone:.0%}: an episode that never reaches "
              f"{milestone:.0%} coverage counts as the max steps ({meta['max_steps']}).{ceiling}",
              paper_line(meta)]
    if any(r.seeds for r in table.rows) and any(m.key == "coverage" for m in table.metrics):
        lines.append(separation_line(table))
    if len(table.setups) > 1:
        lines.append(f"The jobs of this table ran on {len(table.setups)} set-ups that can give different numbers "
                     "for the same seeds: " + "; ".join(table.setups) + ".")
    elif table.setups:
        lines.append(f"Set-up of every job: {table.setups[0]}.")
    few = [r.label for r in table.rows if 0 < len(r.seeds) < MIN_TRIMMED_RUNS]
    if few:
        lines.append(f"With fewer than {MIN_TRIMMED_RUNS} seeds the interquartile mean trims nothing and is the plain "
                     f"mean ({', '.join(few)}).")
    if meta.get("generalisation"):
        gen = meta["generalisation"]
        lines.append(f"Generalisation: trained on {', '.join(gen['train_maps'])}; final evaluation on the unseen "
                     f"{', '.join(gen['eval_maps'])} (learning curves are on the training maps).")
    if table.incomplete:
        lines.append(f"Not in the table ({len(table.incomplete)} incomplete or failed jobs): "
                     + ", ".join(table.incomplete))
    if table.diagnostics is not None:
        lines += ["", *diagnostics_markdown(table.diagnostics)]
    return "\n".join(lines) + "\n"


def _diagnostic_cell(metric: Metric, summary: MetricSummary) -> str:
    """A diagnostic's cell: "–" where no seed measured it; losses and distances to three significant digits."""
    i = summary.interval
    if not summary.values:
        return "–"
    if metric.percent or math.isnan(i.point):
        return metric_cell(metric, summary)
    return f"{i.point:.3g} [{i.low:.3g}, {i.high:.3g}]"


def diagnostics_markdown(diagnostics: DiagnosticsTable) -> list[str]:
    """The mechanism diagnostics as a Markdown table with the sentence that says how to read it."""
    header = ["Method", "Seeds", *(m.title for m in diagnostics.metrics)]
    rows = [[_row_label(row), str(len(row.seeds)), *(_diagnostic_cell(m, row.metrics[m.key])
                                                      for m in diagnostics.metrics)] for row in diagnostics.rows]
    return ["Mechanism diagnostics in the final episodes (IQM over the seeds that measured each [95% CI]): ψ's "
            "balanced accuracy against BFS ≤ k on the true map; the high level's losses over its last training "
            "window (L_adj and L_lm under softmax(Q/T), also where they are not trained on); the chosen subgoals' "
            "BFS distance; option length; the low level's arrival rate, overall and by the subgoal's distance band "
            "(an option lasts at most k steps, or max(k, 2d) under option_limit 'reach'), and the share of "
            "subgoals in the far bands; HRGL's dynamic goal "
            "(its block's uncovered-target density, its BFS distance) and its landmark path's hops.", "",
            *markdown_table(header, rows)]


# --- CSV and JSON ---------------------------------------------------------------------------------------------


def table_csv(table: SuiteTable) -> str:
    buffer = io.StringIO()
    keys = [m.key for m in table.metrics]
    header = ["suite", "profile", "method", "label", "base", "role", "seeds", "reference_ceiling"]
    for key in keys:
        header += [f"{key}_iqm", f"{key}_ci_low", f"{key}_ci_high", f"{key}_mean"]
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for row in table.rows:
        values: list[Any] = [table.suite, table.profile, row.name, row.label, row.base, row.role, len(row.seeds),
                             row.ceiling]
        for key in keys:
            s = row.metrics[key]
            values += [s.interval.point, s.interval.low, s.interval.high, s.mean]
        writer.writerow(values)
    return buffer.getvalue()


def table_json(table: SuiteTable) -> dict[str, Any]:
    return {
        "suite": table.suite, "profile": table.profile, "milestone": table.milestone,
        "max_steps": table.meta["max_steps"], "misses_count_as": table.meta["max_steps"],
        "statistic": STATISTIC,
        "metrics": [{"key": m.key, "title": m.title} for m in table.metrics],
        "budget": table.budget,
        "rows": [{"method": r.name, "label": r.label, "base": r.base, "role": r.role, "seeds": r.seeds,
                  "reference_ceiling": r.ceiling, "metrics": {k: s.as_dict() for k, s in r.metrics.items()}}
                 for r in table.rows],
        "paper": table.meta.get("paper"), "paper_line": paper_line(table.meta), "incomplete": table.incomplete,
        "diagnostics": None if table.diagnostics is None else {
            "metrics": [{"key": m.key, "title": m.title} for m in table.diagnostics.metrics],
            "rows": [{"method": r.name, "label": r.label, "seeds": r.seeds,
                      "metrics": {k: s.as_dict() for k, s in r.metrics.items()}} for r in table.diagnostics.rows]},
    }


@dataclass
class ReportOutput:
    markdown: str
    files: list[Path]
    tables: list[SuiteTable]


def write_report(out: Path, suites: list[str] | None = None, *, plots: bool = True) -> ReportOutput:
    """Tables (and plots) of the run in ``out``; raises OutputError when they cannot be written."""
    out = Path(out)
    run = load_run(out, suites)
    tables = build_tables(run)
    report_dir = out / REPORT_DIR
    files: list[Path] = []
    sections = []
    for table in tables:
        md = table_markdown(table)
        sections.append(md)
        for suffix, text in ((".md", md), (".csv", table_csv(table))):
            path = report_dir / f"{table.suite}{suffix}"
            write_or_raise(lambda p=path, t=text: atomic_write_text(p, t), out)
            files.append(path)
        path = report_dir / f"{table.suite}.json"
        write_or_raise(lambda p=path, t=table: atomic_write_json(p, table_json(t)), out)
        files.append(path)
    markdown = "\n".join(sections)
    if tables:
        path = report_dir / "tables.md"
        write_or_raise(lambda: atomic_write_text(path, markdown), out)
        files.append(path)
    if plots:
        for name, suite in run.suites.items():
            write_or_raise(lambda s=suite, n=name: files.extend(plot_suite(s, out / PLOTS_DIR / n)), out)
    return ReportOutput(markdown, files, tables)
