"""A suite's table from hand-made job records: rows in order, the reference ceiling, failed and absent methods."""

from __future__ import annotations

from pathlib import Path

import pytest

from hrgl_bench.analysis.runs import JobRecord, SuiteResults
from hrgl_bench.analysis.tables import build_table

METHODS = [{"name": "greedy", "label": "Greedy", "base": "greedy", "role": "reference"},
           {"name": "hrgl", "label": "HRGL", "base": "hrgl", "role": "method"},
           {"name": "boustrophedon", "label": "Boustrophedon", "base": "boustrophedon", "role": "reference"},
           {"name": "hrl", "label": "HRL", "base": "hrl", "role": "method"},
           {"name": "random", "label": "Random", "base": "random", "role": "reference"}]


def _job(method: str, seed: int, coverage: float) -> JobRecord:
    final = {"coverage": coverage, "landed": 1.0, "crashed": 0.0, "arrival_0.50": 0.5, "steps_to_0.50": 40.0}
    config = {"job": {"train": {"total_env_steps": 100}, "final_episodes": 2}}
    return JobRecord("s", method, seed, config, {"final": final}, [], [], Path("."))


def test_methods_come_first_and_the_better_classical_reference_is_the_ceiling():
    jobs = [_job("greedy", 0, 0.6), _job("boustrophedon", 0, 0.8), _job("hrgl", 0, 0.7), _job("hrgl", 1, 0.9)]
    suite = SuiteResults("s", {"milestone": 0.5, "methods": METHODS}, jobs, incomplete=["s/hrl/seed0"])
    table = build_table(suite, "smoke")
    # hrl failed (kept, n/a), random never ran here (no row); greedy and boustrophedon keep the suite's order.
    assert [r.name for r in table.rows] == ["hrgl", "hrl", "greedy", "boustrophedon"]
    assert [m.key for m in table.metrics] == ["coverage", "landed", "crashed", "arrival_0.50", "steps_to_0.50"]
    rows = {r.name: r for r in table.rows}
    assert [r.name for r in table.rows if r.ceiling] == ["boustrophedon"]
    assert rows["hrgl"].seeds == [0, 1] and rows["hrgl"].metrics["coverage"].mean == pytest.approx(0.8)
    assert rows["hrl"].seeds == [] and rows["hrl"].metrics["coverage"].interval.n == 0
    assert table.budget == {"total_env_steps": 100, "final_episodes": 2}
