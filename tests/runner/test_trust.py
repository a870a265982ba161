"""Results are trusted only through their recorded hashes; one run per output directory."""

from __future__ import annotations

import io
import json
import os
import shutil
from pathlib import Path

import pytest

from hrgl_bench.analysis.report import table_markdown, write_report
from hrgl_bench.analysis.runs import CorruptRunFileError
from hrgl_bench.runner import results as res
from hrgl_bench.runner.run import EXIT_OK, EXIT_USAGE, RunOptions, run_benchmark
from hrgl_bench.storage import MARKER, CheckpointError, file_sha256


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("trust") / "run"
    options = RunOptions(suites=("urban",), methods=("flat", "greedy"), seeds=2, profile="smoke", workers=0,
                         out=out, quiet=True, plots=False)
    err = io.StringIO()
    assert run_benchmark(options, io.StringIO(), err) == EXIT_OK, err.getvalue()
    return out


@pytest.fixture
def run_copy(finished_run, tmp_path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy)
    return copy


def _table(out: Path):
    report = write_report(out, plots=False)
    (table,) = report.tables
    return table, table_markdown(table)


def test_an_edited_result_never_reaches_a_table(run_copy):
    job = run_copy / "urban" / "greedy" / "seed1"
    final = json.loads((job / "final.json").read_text())
    honest = final["final"]["coverage"]
    final["final"]["coverage"] = 0.123456  # a plausible, valid, edited number
    (job / "final.json").write_text(json.dumps(final))
    table, markdown = _table(run_copy)
    assert "urban/greedy/seed1 (final.json does not match its recorded hash" in markdown
    assert "12.3" not in markdown and honest != 0.123456
    greedy = next(r for r in table.rows if r.name == "greedy")
    assert greedy.seeds == [0]
    # --resume sees the same thing: it would rerun exactly that job.
    spec = next(s for s in _specs() if s.method == "greedy" and s.seed == 1)
    state, reason = res.job_state(res.JobPaths.of(run_copy, spec), spec)
    assert state is res.JobState.CORRUPT and "final.json" in reason


def _specs():
    from hrgl_bench.runner.suites import find_suite, load_suite

    return load_suite(find_suite("urban")).jobs("smoke", ["flat", "greedy"], 2)


def _rehash(job: Path) -> None:
    """What a careful forger does: rewrite the marker's hashes to match the edited files."""
    marker = json.loads((job / MARKER).read_text())
    marker["files"] = {name: file_sha256(job / name) for name in marker["files"]}
    (job / MARKER).write_text(json.dumps(marker))


def test_structurally_wrong_files_are_listed_by_name_not_a_traceback(run_copy):
    job = run_copy / "urban" / "flat" / "seed0"
    (job / "final.json").write_text(json.dumps({"final": {"coverage": "high"}}))
    _rehash(job)
    other = run_copy / "urban" / "flat" / "seed1"
    (other / "trajectory.json").write_text("[[1, 2], 3]")
    _rehash(other)
    _, markdown = _table(run_copy)
    assert "urban/flat/seed0 (final.json has no table of numeric metrics under 'final')" in markdown
    assert "urban/flat/seed1 (trajectory.json is not a list of [row, col] cells)" in markdown


def test_a_corrupt_suite_file_is_named(run_copy):
    (run_copy / "urban" / "suite.json").write_text("{broken")
    with pytest.raises(CorruptRunFileError, match=r"urban/suite.json: unreadable"):
        write_report(run_copy, plots=False)
    (run_copy / "urban" / "suite.json").write_text("[]")
    with pytest.raises(CorruptRunFileError, match="not a suite record"):
        write_report(run_copy, plots=False)


def test_a_changed_checkpoint_is_refused_by_eval_render_and_transfer(run_copy):
    from hrgl_bench.envs.config import TaskConfig
    from hrgl_bench.experiment.job import load_agent
    from hrgl_bench.transfer.jobs import load_suite_jobs

    job = run_copy / "urban" / "flat" / "seed0"
    checkpoint = job / res.CHECKPOINT
    task = TaskConfig(**{k: v for k, v in json.loads((job / "config.json").read_text())["job"]["task"].items()
                         if k not in ("reward",)})
    load_agent(checkpoint, task)  # intact: loads
    checkpoint.write_bytes(checkpoint.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(CheckpointError, match="does not vouch for it .*checkpoint.pt does not match"):
        load_agent(checkpoint, task)
    (suite,) = load_suite_jobs(run_copy, ["urban"])
    assert [(j.method, j.seed) for j in suite.jobs if j.method == "flat"] == [("flat", 1)]
    assert any("urban/flat/seed0" in s for s in suite.skipped)


def test_a_second_run_on_one_directory_names_the_holder(tmp_path):
    out = tmp_path / "run"
    with res.RunLock(out):
        options = RunOptions(suites=("urban",), methods=("greedy",), seeds=1, profile="smoke", workers=0, out=out,
                             quiet=True, plots=False)
        err = io.StringIO()
        assert run_benchmark(options, io.StringIO(), err) == EXIT_USAGE
        line = err.getvalue().strip()
        assert line.count("\n") == 0 and f"is in use by process {os.getpid()}" in line and "--run" in line
        assert not (out / res.MANIFEST).exists()
    # Released: the same run now goes ahead, and the lock file does not make the directory "not empty".
    err = io.StringIO()
    assert run_benchmark(options, io.StringIO(), err) == EXIT_OK, err.getvalue()
