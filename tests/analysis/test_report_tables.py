"""The suite table's statistics where they matter: with 7 synthetic seeds per method the interquartile mean
trims two runs, so it differs from the mean, and the interval must be a stratified bootstrap of it.

Expected values come from scipy (``trim_mean``) and from a bootstrap written here independently of
``hrgl_bench.analysis.stats``: one resample of the seeds with replacement per replicate, the trimmed mean of
each, percentiles of the replicates."""

from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from hrgl_bench.analysis import report, tables
from hrgl_bench.analysis import runs as res
from hrgl_bench.analysis.stats import DEFAULT_REPS

MILESTONE = 0.65
# Skewed on purpose: one bad seed per method drags the mean but not the IQM.
COVERAGE = {
    "hrl": [0.84, 0.86, 0.87, 0.88, 0.90, 0.91, 0.40],
    "achmp": [0.80, 0.81, 0.83, 0.84, 0.85, 0.86, 0.30],
    "greedy": [0.94, 0.945, 0.95, 0.95, 0.955, 0.96, 0.965],
}
MACHINE = {"cpu_model": "AMD EPYC", "cpu_isa": "sse4_2 avx fma avx2", "kernels": "portable",
           "torch_capability": "AVX2", "mkl_cbwr": "COMPATIBLE", "numpy_dispatch": "X86_V3", "python": "3.11.7",
           "torch": "2.13.0+cpu", "numpy": "2.4.6", "mujoco": "4.0.1", "device": "cpu"}


def _final(coverage: float) -> dict:
    keys = ("coverage", "landed", "crashed", f"arrival_{MILESTONE:.2f}", f"steps_to_{MILESTONE:.2f}")
    return dict(zip(keys, (coverage, 1.0, 0.0, float(coverage > MILESTONE), 40.0 + 10 * (1 - coverage)),
                    strict=True))


def _suite(machines: dict[tuple[str, int], dict] | None = None) -> res.SuiteResults:
    methods = [{"name": "hrl", "label": "HRL", "base": "hrl", "role": "method"},
               {"name": "achmp", "label": "ACHMP", "base": "achmp", "role": "method"},
               {"name": "greedy", "label": "Greedy", "base": "greedy", "role": "reference"}]
    meta = {"milestone": MILESTONE, "methods": methods, "max_steps": 100, "description": "synthetic"}
    config = {"job": {"train": {"total_env_steps": 1000}, "final_episodes": 10}}
    jobs = []
    for method, values in COVERAGE.items():
        for seed, value in enumerate(values):
            machine = (machines or {}).get((method, seed), MACHINE)
            final = {"final": _final(value), "machine": machine}
            jobs.append(res.JobRecord("synthetic", method, seed, config, final, [], [], Path("/nowhere")))
    return res.SuiteResults("synthetic", meta, jobs, [])


def _independent_bootstrap(values: list[float], reps: int, seed: int) -> tuple[float, float]:
    rng = np.random.default_rng(seed + 12345)  # another stream than the code's: only the distribution must agree
    values = np.asarray(values)
    draws = np.array([sps.trim_mean(values[rng.integers(0, len(values), len(values))], 0.25) for _ in range(reps)])
    low, high = np.quantile(draws, [0.025, 0.975])
    return float(low), float(high)


@pytest.fixture(scope="module")
def table():
    return tables.build_table(_suite(), "quick")


@pytest.mark.parametrize("method", list(COVERAGE))
def test_each_cell_is_scipys_trimmed_mean_not_the_mean(table, method):
    row = next(r for r in table.rows if r.name == method)
    summary = row.metrics["coverage"]
    values = COVERAGE[method]
    assert summary.interval.point == pytest.approx(sps.trim_mean(values, 0.25), abs=1e-12)
    if method != "greedy":
        assert abs(summary.interval.point - np.mean(values)) > 0.05  # a mean in its place would fail above
    assert summary.mean == pytest.approx(np.mean(values))


@pytest.mark.parametrize("method", list(COVERAGE))
def test_each_interval_matches_an_independent_stratified_bootstrap(table, method):
    interval = next(r for r in table.rows if r.name == method).metrics["coverage"].interval
    low, high = _independent_bootstrap(COVERAGE[method], reps=10_000, seed=0)
    # Two bootstraps of 7 runs agree to Monte-Carlo error; the widths here are 0.01-0.1.
    assert interval.low == pytest.approx(low, abs=0.008)
    assert interval.high == pytest.approx(high, abs=0.008)
    assert DEFAULT_REPS >= 50_000


def test_the_table_claims_only_orderings_its_intervals_separate(table):
    pairs = dict(tables.separated_pairs(table.rows))
    coverage = {r.label: r.metrics["coverage"].interval for r in table.rows}
    for above, below in pairs.items():
        for other in below:
            assert coverage[above].low > coverage[other].high
    assert "Greedy" in pairs and "HRL" in pairs["Greedy"]
    overlap = coverage["HRL"].low <= coverage["ACHMP"].high
    assert ("ACHMP" in pairs.get("HRL", [])) == (not overlap)
    text = report.table_markdown(table)
    assert "orderings the 95% intervals separate: Greedy > " in text


def test_one_set_up_is_stated_and_mixed_set_ups_are_flagged(table):
    assert len(table.setups) == 1 and "AMD EPYC" in report.table_markdown(table)
    other = {**MACHINE, "torch": "2.14.1+cpu"}
    mixed = tables.build_table(_suite({("hrl", 3): other}), "quick")
    assert len(mixed.setups) == 2
    assert "ran on 2 set-ups that can give different numbers" in report.table_markdown(mixed)
    # Under the portable pin the CPU model alone does not split a table; under native kernels it does.
    intel = {**MACHINE, "cpu_model": "Intel Xeon", "cpu_isa": "avx2 avx512f"}
    assert len(tables.build_table(_suite({("hrl", 3): intel}), "quick").setups) == 1
    native = {k: {**v, "kernels": "native"} for k, v in {("hrl", 3): intel}.items()}
    base_native = {(m, s): {**MACHINE, "kernels": "native"} for m in COVERAGE for s in range(7)}
    assert len(tables.build_table(_suite({**base_native, **native}), "quick").setups) == 2


def test_diagnostics_table_takes_the_iqm_over_the_seeds_that_measured_each_key():
    suite = _suite()
    accuracy = [0.9, 0.8, float("nan"), 0.95, 0.7, 0.85, 0.6]  # seed 2's psi never trained
    for job in suite.jobs:
        if job.method == "achmp":
            job.final["diagnostics"] = {"diag_psi_accuracy": accuracy[job.seed], "diag_option_length": 4.0 + job.seed,
                                        "diag_loss_adj": 0.1 * job.seed}
        elif job.method == "hrl":
            job.final["diagnostics"] = {"diag_option_length": 5.0}
    diag = tables.build_diagnostics(suite)
    assert [m.key for m in diag.metrics] == ["diag_psi_accuracy", "diag_loss_adj", "diag_option_length"]
    rows = {r.name: r for r in diag.rows}
    assert set(rows) == {"hrl", "achmp"}  # the planner has no diagnostics, so no row
    finite = [a for a in accuracy if a == a]
    assert rows["achmp"].metrics["diag_psi_accuracy"].values == finite
    assert rows["achmp"].metrics["diag_psi_accuracy"].interval.point == pytest.approx(sps.trim_mean(finite, 0.25))
    assert rows["achmp"].metrics["diag_option_length"].interval.point == pytest.approx(
        sps.trim_mean(np.arange(7) + 4.0, 0.25))
    assert rows["hrl"].metrics["diag_psi_accuracy"].values == []
    markdown = "\n".join(report.diagnostics_markdown(diag))
    hrl_line = next(line for line in markdown.splitlines() if line.startswith("| HRL"))
    assert hrl_line.split("|")[3].strip() == "–" and "5 [5, 5]" in hrl_line
    assert tables.build_diagnostics(_suite()) is None
