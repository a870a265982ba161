"""The transfer tables: per job the means over its episodes; per method the interquartile mean over seeds with its
95% stratified-bootstrap CI, as in the runner's tables (:mod:`hrgl_bench.analysis.stats`), of each metric, of the
paired transfer gap and of the robustness changes; and their Markdown, CSV and JSON files under ``OUT/transfer/``."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrgl_bench.agents.registry import HIERARCHICAL
from hrgl_bench.analysis.report import markdown_table
from hrgl_bench.analysis.stats import Interval, bootstrap_interval, iqm
from hrgl_bench.analysis.tables import MIN_TRIMMED_RUNS
from hrgl_bench.envs.quadrotor.disturbances import VARIANTS
from hrgl_bench.envs.task import milestone_key
from hrgl_bench.runner.results import atomic_write_json, atomic_write_text
from hrgl_bench.transfer.evaluate import UnitResult
from hrgl_bench.transfer.jobs import SuiteJobs
from hrgl_bench.transfer.terms import GRID, MUJOCO, NOMINAL, TransferError

GAP_GOAL_PP = 2.0
"""The issue's goal: the discrete-mode transfer gap of the hierarchical methods within this many points."""
TRANSFER_DIR = "transfer"


# --- aggregation ----------------------------------------------------------------------------------------------


def job_metrics(records: Sequence[Mapping[str, Any]], milestone: float, max_steps: int) -> dict[str, float]:
    """Means over a job's episodes; milestone misses count as ``max_steps`` steps (as in the runner's tables)."""
    key = milestone_key(milestone)
    if any(key not in r for r in records):
        raise TransferError(f"episode metrics lack '{key}': the task's milestones do not include {milestone}")

    def average(values: Iterable[float]) -> float:
        arr = np.asarray(list(values), dtype=np.float64)
        return float(arr.mean()) if arr.size else float("nan")

    reached = [r[key] >= 0 for r in records]
    out = {
        "coverage": average(r["coverage"] for r in records),
        "landed": average(float(r["landed"]) for r in records),
        "crashed": average(float(r["crashed"]) for r in records),
        "cral": average(r["cral"] for r in records),
        "steps": average(r["steps"] for r in records),
        "arrival": average(reached),
        "steps_to_milestone": average(r[key] if ok else max_steps for r, ok in zip(records, reached, strict=True)),
    }
    if records and "flight_time" in records[0]:
        out.update({
            "flight_time": average(r["flight_time"] for r in records),
            "energy_kj": average(r["energy"] / 1000.0 for r in records),
            # A ratio of the means: an episode that covers nothing still spends its energy on the job's cells.
            "energy_per_cell": average(r["energy"] for r in records) / max(average(r["covered_targets"]
                                                                                  for r in records), 1e-9),
            "nfz_entries": average(r["nfz_entries"] for r in records),
            "collision": average(r["termination"] == "collision" for r in records),
            "diverged": average(r["termination"] == "diverged" for r in records),
        })
    return out


def interval(values: Sequence[float]) -> Interval:
    """The interquartile mean over seeds and its 95% stratified-bootstrap CI: the statistic of the runner's tables
    (:mod:`hrgl_bench.analysis.stats`), so a transfer table's grid column reads like the suite table's."""
    clean = [float(v) for v in values if not math.isnan(float(v))]
    if not clean:
        return Interval(float("nan"), float("nan"), float("nan"), 0)
    return bootstrap_interval(np.array(clean), iqm)


@dataclass(frozen=True)
class Column:
    key: str
    header: str
    kind: str
    """'rate' (shown x100), 'pp' (a difference of rates, shown in percentage points x100) or 'value'."""


TRANSFER_COLUMNS = (
    Column("coverage_grid", "grid coverage %", "rate"),
    Column("coverage_mujoco", "MuJoCo coverage %", "rate"),
    Column("gap", "gap (pp)", "pp"),
    Column("arrival_grid", "arrival grid %", "rate"),
    Column("arrival_mujoco", "arrival MuJoCo %", "rate"),
    Column("steps_grid", "steps to milestone grid", "value"),
    Column("steps_mujoco", "steps to milestone MuJoCo", "value"),
    Column("flight_time", "flight time s", "value"),
    Column("energy_kj", "energy kJ", "value"),
    Column("energy_per_cell", "energy per covered cell J", "value"),
    Column("crashed", "crashes %", "rate"),
    Column("collision", "collisions %", "rate"),
    Column("nfz_entries", "NFZ entries", "value"),
    Column("landed_grid", "landed grid %", "rate"),
    Column("landed_mujoco", "landed MuJoCo %", "rate"),
)


@dataclass(frozen=True)
class TableRow:
    method: str
    label: str
    mode: str
    seeds: int
    cells: dict[str, Any]
    """Column key to :class:`~hrgl_bench.analysis.stats.Interval`."""


@dataclass(frozen=True)
class SuiteTables:
    suite: str
    milestone: float
    transfer: tuple[TableRow, ...]
    robustness: tuple[TableRow, ...]
    variants: tuple[str, ...]
    robust_mode: str
    hierarchical: frozenset[str]
    """The suite's hierarchical methods (the gap goal's rows)."""


def _per_seed(results: Mapping[tuple, dict[str, float]], suite: str, method: str, env: str, mode: str,
              variant: str) -> dict[int, dict[str, float]]:
    return {key[2]: metrics for key, metrics in results.items()
            if key[0] == suite and key[1] == method and key[3] == env and key[4] == mode and key[5] == variant}


def _paired(a: Mapping[int, dict[str, float]], b: Mapping[int, dict[str, float]], key: str) -> list[float]:
    return [a[s][key] - b[s][key] for s in sorted(set(a) & set(b))]


def _column(per_seed: Mapping[int, dict[str, float]], key: str) -> list[float]:
    return [per_seed[s].get(key, float("nan")) for s in sorted(per_seed)]


def transfer_row(results: Mapping[tuple, dict[str, float]], suite: SuiteJobs, method: str, mode: str) -> TableRow:
    grid = _per_seed(results, suite.name, method, GRID, "discrete", NOMINAL)
    flown = _per_seed(results, suite.name, method, MUJOCO, mode, NOMINAL)
    cells = {
        "coverage_grid": interval(_column(grid, "coverage")),
        "coverage_mujoco": interval(_column(flown, "coverage")),
        "gap": interval(_paired(flown, grid, "coverage")),
        "arrival_grid": interval(_column(grid, "arrival")),
        "arrival_mujoco": interval(_column(flown, "arrival")),
        "steps_grid": interval(_column(grid, "steps_to_milestone")),
        "steps_mujoco": interval(_column(flown, "steps_to_milestone")),
        "landed_grid": interval(_column(grid, "landed")),
        "landed_mujoco": interval(_column(flown, "landed")),
    }
    for key in ("flight_time", "energy_kj", "energy_per_cell", "crashed", "collision", "nfz_entries"):
        cells[key] = interval(_column(flown, key))
    return TableRow(method, suite.labels[method], mode, len(flown), cells)


def robustness_row(results: Mapping[tuple, dict[str, float]], suite: SuiteJobs, method: str, mode: str,
                   variants: Sequence[str]) -> TableRow:
    nominal = _per_seed(results, suite.name, method, MUJOCO, mode, NOMINAL)
    cells: dict[str, Any] = {}
    for name in variants:
        flown = _per_seed(results, suite.name, method, MUJOCO, mode, name)
        cells[f"{name}:coverage"] = interval(_column(flown, "coverage"))
        cells[f"{name}:change"] = interval(_paired(flown, nominal, "coverage"))
        cells[f"{name}:crashed"] = interval(_column(flown, "crashed"))
        cells[f"{name}:landed"] = interval(_column(flown, "landed"))
    return TableRow(method, suite.labels[method], mode, len(nominal), cells)


def build_tables(results: Mapping[tuple, dict[str, float]], suites: Sequence[SuiteJobs], modes: Sequence[str],
                 variants: Sequence[str]) -> list[SuiteTables]:
    tables = []
    chosen = (NOMINAL, *[v for v in variants if v != NOMINAL])
    for suite in suites:
        transfer, robust = [], []
        bases = {j.method: j.base for j in suite.jobs}
        for mode in modes:
            for method in suite.labels:
                transfer.append(transfer_row(results, suite, method, mode))
        robust_mode = modes[0]
        for method in suite.labels:
            robust.append(robustness_row(results, suite, method, robust_mode, chosen))
        hierarchical = frozenset(m for m, b in bases.items() if b in HIERARCHICAL)
        tables.append(SuiteTables(suite.name, suite.milestone, tuple(transfer), tuple(robust), chosen, robust_mode,
                                  hierarchical))
    return tables


# --- Markdown, CSV and JSON -----------------------------------------------------------------------------------


def _scale(kind: str) -> float:
    return 100.0 if kind in ("rate", "pp") else 1.0


def format_interval(value, kind: str) -> str:
    """``point [low, high]`` (rates in %, differences in signed percentage points); '-' without data."""
    if value.n == 0 or math.isnan(value.point):
        return "-"
    s = _scale(kind)
    sign = "+" if kind == "pp" else ""
    return f"{value.point * s:{sign}.1f} [{value.low * s:{sign}.1f}, {value.high * s:{sign}.1f}]"


def _markdown(headers: list[str], rows: list[list[str]]) -> str:
    return "\n".join(markdown_table(headers, rows))


def _few_seeds(rows: Sequence[TableRow]) -> str:
    """The runner's note: below MIN_TRIMMED_RUNS seeds the interquartile mean is the plain mean."""
    few = sorted({r.label for r in rows if 0 < r.seeds < MIN_TRIMMED_RUNS})
    return (f"\n\nWith fewer than {MIN_TRIMMED_RUNS} seeds the interquartile mean trims nothing and is the plain "
            f"mean ({', '.join(few)}).") if few else ""


def transfer_markdown(table: SuiteTables) -> str:
    headers = ["method", "mode", "seeds", *(c.header for c in TRANSFER_COLUMNS)]
    rows = [[r.label, r.mode, str(r.seeds), *(format_interval(r.cells[c.key], c.kind) for c in TRANSFER_COLUMNS)]
            for r in table.transfer]
    title = (f"### {table.suite}: grid to MuJoCo transfer (interquartile mean over seeds [95% stratified-bootstrap "
             f"CI]; milestone {table.milestone:.0%}; gap = MuJoCo - grid coverage of the same episodes, per seed)")
    return f"{title}\n\n{_markdown(headers, rows)}{_few_seeds(table.transfer)}\n"


def robustness_markdown(table: SuiteTables) -> str:
    headers = ["method", "mode", "seeds", *(f"{v}: coverage %{'' if v == NOMINAL else ' (change pp)'}; crashes %"
                                            for v in table.variants)]
    rows = [[r.label, r.mode, str(r.seeds), *(_robustness_cell(r, v) for v in table.variants)]
            for r in table.robustness]
    legend = "; ".join(f"{v}: {VARIANTS[v].label}" for v in table.variants if v != NOMINAL)
    title = (f"### {table.suite}: robustness in MuJoCo, {table.robust_mode} mode (interquartile mean over seeds [95% "
             "stratified-bootstrap CI]; change = variant - nominal coverage, per seed)")
    note = f"Variants: {legend}." if legend else "No robustness variant was flown (--variants none): nominal only."
    return f"{title}\n\n{_markdown(headers, rows)}\n\n{note}{_few_seeds(table.robustness)}\n"


def _robustness_cell(row: TableRow, variant_name: str) -> str:
    text = format_interval(row.cells[f"{variant_name}:coverage"], "rate")
    change, crashed = row.cells[f"{variant_name}:change"], row.cells[f"{variant_name}:crashed"]
    if variant_name != NOMINAL and change.n:
        text += f" ({change.point * 100:+.1f})"
    return text + (f"; {crashed.point * 100:.0f}" if crashed.n else "")


def goal_line(table: SuiteTables) -> str:
    """The issue's goal, checked: the hierarchical methods' discrete-mode gap within GAP_GOAL_PP points."""
    rows = [r for r in table.transfer if r.mode == "discrete" and r.method in table.hierarchical]
    if not rows:
        return f"{table.suite}: no hierarchical method in discrete mode to check the transfer gap goal"
    parts, ok = [], True
    for r in rows:
        gap = r.cells["gap"]
        parts.append(f"{r.label} {format_interval(gap, 'pp')} pp")
        ok = ok and gap.n > 0 and abs(gap.point) * 100 <= GAP_GOAL_PP
    verdict = "within" if ok else "NOT within"
    return (f"{table.suite}: discrete-mode transfer gap of the hierarchical methods: {'; '.join(parts)} -> "
            f"{verdict} {GAP_GOAL_PP:g} pp")


def _rows_csv(table: SuiteTables, rows: Sequence[TableRow]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["suite", "method", "label", "mode", "seeds", "metric", "point", "low", "high", "n"])
    for r in rows:
        for key, value in r.cells.items():
            writer.writerow([table.suite, r.method, r.label, r.mode, r.seeds, key, value.point, value.low,
                             value.high, value.n])
    return buffer.getvalue()


def _episodes_csv(units: Sequence[UnitResult]) -> str:
    keys: list[str] = []
    for result in units:
        for record in result.records:
            keys.extend(k for k in record if k not in keys)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["suite", "method", "seed", "env", "mode", "variant", "episode", *keys])
    for result in units:
        for i, record in enumerate(result.records):
            writer.writerow([*result.unit.key, i, *(record.get(k, "") for k in keys)])
    return buffer.getvalue()


def _row_json(row: TableRow) -> dict[str, Any]:
    return {"method": row.method, "label": row.label, "mode": row.mode, "seeds": row.seeds,
            "cells": {k: v.as_dict() for k, v in row.cells.items()}}


def write_outputs(out: Path, tables: Sequence[SuiteTables], units: Sequence[UnitResult],
                  settings: Mapping[str, Any]) -> list[Path]:
    """The transfer files under ``out/transfer/`` (atomic writes); returns their paths."""
    folder = Path(out) / TRANSFER_DIR
    written = []
    for table in tables:
        written.append(atomic_write_text(folder / f"{table.suite}_transfer.md",
                                         transfer_markdown(table) + "\n" + goal_line(table) + "\n"))
        written.append(atomic_write_text(folder / f"{table.suite}_transfer.csv", _rows_csv(table, table.transfer)))
        written.append(atomic_write_text(folder / f"{table.suite}_robustness.md", robustness_markdown(table)))
        written.append(atomic_write_text(folder / f"{table.suite}_robustness.csv",
                                         _rows_csv(table, table.robustness)))
    written.append(atomic_write_text(folder / "episodes.csv", _episodes_csv(units)))
    document = {
        "settings": dict(settings),
        "suites": {t.suite: {"milestone": t.milestone, "robust_mode": t.robust_mode, "variants": list(t.variants),
                             "transfer": [_row_json(r) for r in t.transfer],
                             "robustness": [_row_json(r) for r in t.robustness], "goal": goal_line(t)}
                   for t in tables},
        "units": [{"suite": u.unit.job.suite, "method": u.unit.job.method, "seed": u.unit.job.seed,
                   "env": u.unit.env, "mode": u.unit.mode, "variant": u.unit.variant,
                   "episode_seed": u.unit.episode_seed, "wall_time": u.wall_time, "episodes": u.records}
                  for u in units],
    }
    written.append(atomic_write_json(folder / "transfer.json", document))
    return written
