"""The transfer tables of the tiny run: rows, columns, intervals, the paired gap and changes, and the files."""

import csv
import io
import json

import pytest

from hrgl_bench.transfer.tables import TRANSFER_COLUMNS
from tests.transfer.helpers import EPISODES


def test_transfer_table_rows_columns_and_intervals(report):
    (table,) = report.tables
    assert table.suite == "tiny" and table.hierarchical == frozenset({"hrl"})
    assert [(r.method, r.mode) for r in table.transfer] == [("hrl", "discrete"), ("greedy", "discrete"),
                                                            ("hrl", "subgoal")]
    for row in table.transfer:
        assert row.seeds == 2 and set(row.cells) == {c.key for c in TRANSFER_COLUMNS}
        for key, value in row.cells.items():
            assert value.n == 2, key
            assert value.low <= value.point <= value.high, key
        gap = row.cells["gap"].point
        assert gap == pytest.approx(row.cells["coverage_mujoco"].point - row.cells["coverage_grid"].point)
        assert row.cells["flight_time"].point > 0 and row.cells["energy_kj"].point > 0


def test_robustness_table_has_every_variant(report):
    (table,) = report.tables
    assert table.variants == ("nominal", "wind", "noise") and table.robust_mode == "discrete"
    assert [r.method for r in table.robustness] == ["hrl", "greedy"]
    for row in table.robustness:
        for v in table.variants:
            assert row.cells[f"{v}:coverage"].n == 2
        # The change is the paired difference from nominal: with the same seeds, the difference of the means.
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
    rows = list(csv.DictReader(io.StringIO((folder / "tiny_transfer.csv").read_text())))
    assert {r["metric"] for r in rows} == {c.key for c in TRANSFER_COLUMNS}
    episodes = list(csv.DictReader(io.StringIO((folder / "episodes.csv").read_text())))
    assert len(episodes) == EPISODES * len(report.units)
    assert {e["variant"] for e in episodes} == {"nominal", "wind", "noise"}
    document = json.loads((folder / "transfer.json").read_text())
    assert document["settings"]["episodes"] == EPISODES
    assert len(document["suites"]["tiny"]["transfer"]) == 3
    robust = (folder / "tiny_robustness.md").read_text()
    assert "| wind: coverage % (change pp); crashes % |" in robust and "noise: position noise sd 0.2 cells" in robust
