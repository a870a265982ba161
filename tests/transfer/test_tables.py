"""The transfer tables of the tiny run: rows, columns, intervals, the paired gap and changes, and the files."""

import csv
import dataclasses
import io
import json

import numpy as np
import pytest

from hrgl_bench.analysis.stats import bootstrap_interval, iqm
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.transfer.jobs import SuiteJobs, TransferJob
from hrgl_bench.transfer.tables import (
    TRANSFER_COLUMNS,
    build_tables,
    job_metrics,
    robustness_markdown,
    transfer_markdown,
)
from tests.transfer.helpers import EPISODES


def test_transfer_table_rows_columns_and_intervals(report):
    (table,) = report.tables
    assert table.suite == "tiny" and table.hierarchical == frozenset({"hrl"})
    assert [(r.method, r.mode) for r in table.transfer] == [("hrl", "discrete"), ("greedy", "discrete"),
                                                            ("hrl", "subgoal"), ("greedy", "subgoal")]
    for row in table.transfer:
        assert row.seeds == 2 and set(row.cells) == {c.key for c in TRANSFER_COLUMNS}
        for key, value in row.cells.items():
            assert value.n == 2, key
            assert value.low <= value.point <= value.high, key
        # 2 seeds: the interquartile mean trims nothing, so the paired gap's is the difference of the coverages'.
        gap = row.cells["gap"].point
        assert gap == pytest.approx(row.cells["coverage_mujoco"].point - row.cells["coverage_grid"].point)
        assert row.cells["flight_time"].point > 0 and row.cells["energy_kj"].point > 0
        assert row.cells["energy_per_cell"].point > 0


def test_robustness_table_has_every_variant(report):
    (table,) = report.tables
    assert table.variants == ("nominal", "wind", "noise") and table.robust_mode == "discrete"
    assert [r.method for r in table.robustness] == ["hrl", "greedy"]
    for row in table.robustness:
        for v in table.variants:
            assert row.cells[f"{v}:coverage"].n == 2
        # The change is the paired difference from nominal: with 2 seeds the interquartile mean trims nothing, so
        # with the same seeds it is the difference of the two coverages' statistics.
        for v in table.variants[1:]:
            expected = row.cells[f"{v}:coverage"].point - row.cells["nominal:coverage"].point
            assert row.cells[f"{v}:change"].point == pytest.approx(expected, abs=1e-12), v


def test_files_are_written(report):
    folder = report.out / "transfer"
    names = {p.name for p in folder.iterdir()}
    assert {"tiny_transfer.md", "tiny_transfer.csv", "tiny_robustness.md", "tiny_robustness.csv", "episodes.csv",
            "transfer.json"} <= names
    md = (folder / "tiny_transfer.md").read_text()
    assert "| method | mode | seeds | grid coverage % | MuJoCo coverage % | gap (pp) |" in md
    assert "tiny: discrete-mode transfer gap of the hierarchical methods: HRL" in md
    assert "interquartile mean over seeds" in md and "With fewer than 4 seeds the interquartile mean trims" in md
    rows = list(csv.DictReader(io.StringIO((folder / "tiny_transfer.csv").read_text())))
    assert {r["metric"] for r in rows} == {c.key for c in TRANSFER_COLUMNS}
    episodes = list(csv.DictReader(io.StringIO((folder / "episodes.csv").read_text())))
    assert len(episodes) == EPISODES * len(report.units)
    assert {e["variant"] for e in episodes} == {"nominal", "wind", "noise"}
    document = json.loads((folder / "transfer.json").read_text())
    assert document["settings"]["episodes"] == EPISODES
    assert len(document["suites"]["tiny"]["transfer"]) == 4
    robust = (folder / "tiny_robustness.md").read_text()
    assert "| wind: coverage % (change pp); crashes % |" in robust and "noise: position noise sd 0.2 cells" in robust


def _flown(coverage: float) -> dict[str, float]:
    return {"coverage": coverage, "arrival": 1.0, "steps_to_milestone": 10.0, "landed": 1.0, "crashed": 0.0,
            "flight_time": 5.0, "energy_kj": 1.0, "collision": 0.0, "nfz_entries": 0.0}


def test_tables_take_the_interquartile_mean_over_seeds_as_the_suite_tables_do():
    seeds = range(4)
    jobs = tuple(TransferJob("s", "greedy", "Greedy", "greedy", seed, TaskConfig(), None) for seed in seeds)
    suite = SuiteJobs("s", 0.3, 20, jobs, {"greedy": "Greedy"})
    grid, flown = [0.1, 0.2, 0.3, 1.0], [0.1, 0.2, 0.3, 0.2]
    results = {("s", "greedy", s, "grid", "discrete", "nominal"): _flown(grid[s]) for s in seeds}
    results |= {("s", "greedy", s, "mujoco", "discrete", "nominal"): _flown(flown[s]) for s in seeds}
    (table,) = build_tables(results, [suite], ("discrete",), ())
    (row,) = table.transfer
    # floor(0.25 * 4) = 1 seed trimmed at each end: the middle two (the mean would give 0.4 and 0.2).
    assert row.cells["coverage_grid"].point == pytest.approx(0.25)
    assert row.cells["coverage_mujoco"].point == pytest.approx(0.2)
    # The gap's statistic is over the paired per-seed differences [0, 0, 0, -0.8], not a difference of statistics.
    assert row.cells["gap"].point == pytest.approx(0.0)
    assert row.cells["gap"] == bootstrap_interval(np.array([0.0, 0.0, 0.0, -0.8]), iqm)
    markdown = transfer_markdown(table)
    assert "| Greedy | discrete | 4 | 25.0 [" in markdown and "trims nothing" not in markdown


def test_a_robustness_table_without_variants_says_so(report):
    (table,) = report.tables
    nominal_only = dataclasses.replace(table, variants=("nominal",))
    text = robustness_markdown(nominal_only)
    assert "Variants: ." not in text and "No robustness variant was flown (--variants none)" in text
    assert "Variants: wind: " in robustness_markdown(table)


def test_energy_per_covered_cell_is_the_jobs_energy_over_its_covered_cells():
    def episode(energy: float, covered: int) -> dict:
        return {"coverage": covered / 10, "landed": True, "crashed": False, "cral": covered / 10, "steps": 5,
                "steps_to_0.30": -1, "flight_time": 10.0, "energy": energy, "nfz_entries": 0, "termination": "landed",
                "covered_targets": covered}

    # An episode that covers nothing still spent its 3 kJ: (1000 + 3000) J over (2 + 0) cells.
    metrics = job_metrics([episode(1000.0, 2), episode(3000.0, 0)], 0.3, 20)
    assert metrics["energy_per_cell"] == pytest.approx(2000.0)
