"""A partial transfer (``--methods``) adds its rows to the run's earlier transfer tables instead of replacing them."""

import csv
import io
import shutil

import pytest

from hrgl_bench.transfer.run import TransferOptions, run_transfer
from hrgl_bench.transfer.terms import TransferError


@pytest.fixture
def run_copy(tiny_run, tmp_path):
    source, suites = tiny_run
    out = shutil.copytree(source, tmp_path / "run")
    shutil.rmtree(out / "transfer", ignore_errors=True)  # the package fixture's transfer, if it ran first
    return out, suites


def _transfer(out, suites, methods, **options):
    err = io.StringIO()
    settings = {"episodes": 1, "variants": (), **options}
    report = run_transfer(TransferOptions(suites=("tiny",), out=out, methods=methods, workers=0, suite_dirs=(suites,),
                                          **settings), err)
    return report, err.getvalue()


def _rows(markdown: str) -> dict[str, str]:
    return {line.split("|")[1].strip(): line for line in markdown.splitlines() if line.startswith("| ")}


def test_a_partial_transfer_keeps_the_other_methods_rows(run_copy):
    out, suites = run_copy
    _transfer(out, suites, ("hrl",), modes=("discrete", "subgoal"), variants=("wind",))
    first = (out / "transfer" / "tiny_transfer.md").read_text()
    assert "HRL" in _rows(first) and "Greedy frontier" not in _rows(first)

    report, err = _transfer(out, suites, ("greedy",))
    merged = (out / "transfer" / "tiny_transfer.md").read_text()
    assert "adding to the earlier results" in err and "tiny/hrl kept" in err
    assert "4 evaluations of 1 episodes" in err  # only greedy's grid and nominal flights, 2 seeds
    rows = _rows(merged)
    assert "Greedy frontier" in rows
    # HRL's rows are the earlier ones, digit for digit, in both modes; greedy was flown in discrete mode only.
    hrl_rows = [line for line in first.splitlines() if line.startswith("| HRL |")]
    assert len(hrl_rows) == 2 and all(line in merged for line in hrl_rows)
    robust = (out / "transfer" / "tiny_robustness.md").read_text()
    assert "wind" in robust  # the union of the two transfers' variants; greedy, not flown in wind, shows '-'
    greedy_robust = next(line for line in robust.splitlines() if line.startswith("| Greedy frontier |"))
    assert greedy_robust.rstrip(" |").endswith("-")
    episodes = list(csv.DictReader(io.StringIO((out / "transfer" / "episodes.csv").read_text())))
    assert {e["method"] for e in episodes} == {"hrl", "greedy"}
    assert {t.suite for t in report.tables} == {"tiny"}


def test_a_partial_transfer_of_other_episodes_is_refused_but_a_full_one_starts_anew(run_copy):
    out, suites = run_copy
    _transfer(out, suites, ("hrl",))
    with pytest.raises(TransferError, match=r"transfer\.json holds a transfer with episodes = 1, this one has 2"):
        _transfer(out, suites, ("greedy",), episodes=2)
    # Every method evaluated again: nothing earlier is kept, so nothing needs to pair with it.
    report, err = _transfer(out, suites, None, episodes=2)
    assert "adding to" not in err and {r.method for t in report.tables for r in t.transfer} == {"hrl", "greedy"}


def test_an_earlier_transfer_file_that_is_not_one_is_named(run_copy):
    out, suites = run_copy
    (out / "transfer").mkdir()
    (out / "transfer" / "transfer.json").write_text("{not json")
    with pytest.raises(TransferError, match=r"transfer\.json: not a transfer result"):
        _transfer(out, suites, ("greedy",))
