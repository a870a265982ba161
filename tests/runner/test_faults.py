"""Faults: a killed run resumes to the same tables, a failing job is recorded and the others go on, a full
disk or an unwritable output is reported without losing finished jobs."""

from __future__ import annotations

import dataclasses
import errno
import io
import json
import os
import signal
from pathlib import Path

import pytest

from hrgl_bench import storage
from hrgl_bench.runner.run import EXIT_FAILED, EXIT_OK, EXIT_OUTPUT, RunOptions, run_benchmark
from tests.runner.helpers import cli, complete_markers, pid_gone, start_cli, wait_for, worker_pids
from tests.runner.test_e2e import markdown_table

pytestmark = pytest.mark.slow  # end-to-end runs: -m "not slow" leaves them out

SMOKE = ("--profile", "smoke", "--seeds", "2", "--quiet", "--no-plots")


def rows_of(report_json: Path) -> dict[str, dict]:
    return {row["method"]: row for row in json.loads(report_json.read_text())["rows"]}


def test_sigkill_then_resume_runs_only_the_missing_jobs_and_gives_the_same_tables(smoke_run, tmp_path):
    out = tmp_path / "run"
    log = tmp_path / "first.log"
    methods = ("--methods", "hrl,flat,greedy")
    proc = start_cli("run", "--suite", "urban", *methods, "--workers", "1", "--run", str(out), *SMOKE, stderr_path=log)
    try:
        wait_for(lambda: len(complete_markers(out)) >= 2, 120, "two complete jobs")
    finally:
        proc.kill()
        proc.wait(timeout=30)
    pids = worker_pids(log.read_text())
    assert pids, log.read_text()
    wait_for(lambda: all(pid_gone(p) for p in pids), 15, "the workers to exit with their driver")
    before = complete_markers(out)
    assert 2 <= len(before) < 6, "the kill should land mid-run"

    resumed = cli("run", "--suite", "urban", *methods, "--workers", "2", "--run", str(out), "--resume", *SMOKE)
    assert resumed.returncode == EXIT_OK, resumed.stderr
    assert f"{6 - len(before)} jobs to run, {len(before)} already complete" in resumed.stderr
    after = complete_markers(out)
    assert len(after) == 6
    assert {p: after[p] for p in before} == before, "a complete job was rerun"
    # The same rows, to the last digit, as the uninterrupted two-suite run.
    full = rows_of(smoke_run.out / "report" / "urban.json")
    resumed_rows = rows_of(out / "report" / "urban.json")
    assert set(resumed_rows) == {"hrl", "flat", "greedy"}
    for method, row in resumed_rows.items():
        assert row == full[method], method
    full_lines = markdown_table(smoke_run.proc.stdout, "urban").splitlines()
    for line in markdown_table(resumed.stdout, "urban").splitlines():
        if line.startswith(("| HRL", "| Flat", "| Greedy")):
            assert line in full_lines


def test_sigint_stops_the_run_cleanly_and_resume_finishes_it(smoke_run, tmp_path):
    out = tmp_path / "run"
    log = tmp_path / "first.log"
    methods = ("--methods", "hrl,flat,greedy")
    # A new session stands for a terminal's foreground group: Ctrl-C signals the driver and its workers.
    proc = start_cli("run", "--suite", "urban", *methods, "--workers", "2", "--run", str(out), *SMOKE,
                     stderr_path=log, new_session=True)
    try:
        # Smoke jobs take about a second, so interrupt as soon as the first job has started, not finished:
        # waiting for a finished job let the whole run end before the signal arrived.
        wait_for(lambda: log.exists() and "start urban/" in log.read_text(), 120, "a started job")
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = log.read_text()
    assert code == 130, text
    assert "interrupted" in text and "--resume" in text
    pids = worker_pids(text)
    wait_for(lambda: all(pid_gone(p) for p in pids), 15, "the workers to stop")
    before = complete_markers(out)
    resumed = cli("run", "--suite", "urban", *methods, "--workers", "2", "--run", str(out), "--resume", *SMOKE)
    assert resumed.returncode == EXIT_OK, resumed.stderr
    assert f"{len(before)} already complete" in resumed.stderr
    after = complete_markers(out)
    assert len(after) == 6 and {p: after[p] for p in before} == before
    full = rows_of(smoke_run.out / "report" / "urban.json")
    for method, row in rows_of(out / "report" / "urban.json").items():
        assert row == full[method], method


def test_partial_and_corrupt_jobs_rerun(tmp_path):
    code, first, _ = run_in_process(tmp_path, workers=0)
    assert code == EXIT_OK
    out = tmp_path / "run"
    partial = out / "urban" / "flat" / "seed0"
    (partial / "COMPLETE").unlink()  # as if killed just before the marker
    corrupt = out / "urban" / "greedy" / "seed1"
    (corrupt / "final.json").write_text('{"final": {"coverage": 0.0}}')  # no longer matches its hash
    kept = complete_markers(out)
    code, again, err = run_in_process(tmp_path, workers=0, resume=True)
    assert code == EXIT_OK, err
    assert "2 jobs to run, 2 already complete" in err
    assert again == first
    after = complete_markers(out)
    assert all(after[p] == kept[p] for p in kept if p.parent not in (partial, corrupt))


def run_in_process(tmp_path: Path, **changes) -> tuple[int, str, str]:
    options = RunOptions(suites=("urban",), methods=("flat", "greedy"), seeds=2, profile="smoke", workers=2,
                         out=tmp_path / "run", quiet=True, plots=False)
    options = dataclasses.replace(options, **changes)
    out, err = io.StringIO(), io.StringIO()
    code = run_benchmark(options, out, err)
    return code, out.getvalue(), err.getvalue()


def test_a_job_that_raises_is_recorded_and_the_others_go_on(tmp_path):
    code, out, err = run_in_process(tmp_path, job_function="tests.runner.faulty:run_job_raising_for_flat")
    assert code == EXIT_FAILED
    assert "2 job(s) failed: urban/flat/seed0, urban/flat/seed1" in err
    for seed in (0, 1):
        error = json.loads((tmp_path / "run" / "urban" / "flat" / f"seed{seed}" / "error.json").read_text())
        assert error["error"] == f"InjectedFault: injected failure in urban/flat/seed{seed}"
        assert "Traceback (most recent call last)" in error["traceback"]
        assert "run_job_raising_for_flat" in error["traceback"]
        assert (tmp_path / "run" / "urban" / "greedy" / f"seed{seed}" / "COMPLETE").exists()
    table = markdown_table(out, "urban")
    assert "| Flat DDQN | 0 | n/a | n/a | n/a |" in table
    assert "Not in the table (2 incomplete or failed jobs): urban/flat/seed0, urban/flat/seed1" in table
    # The failed jobs rerun on --resume; the complete ones do not.
    code, _, err = run_in_process(tmp_path, resume=True, workers=0)
    assert code == EXIT_OK, err
    assert "2 jobs to run, 2 already complete" in err


def test_a_worker_that_dies_fails_its_job_and_is_replaced(tmp_path):
    code, _, err = run_in_process(tmp_path, seeds=1, job_function="tests.runner.faulty:run_job_exiting_for_flat")
    assert code == EXIT_FAILED
    assert "worker process died (exit code 3)" in err
    assert len(complete_markers(tmp_path / "run")) == 1


def test_full_disk_is_reported_and_finished_jobs_are_kept(tmp_path, monkeypatch):
    real = storage.atomic_write
    finals = []

    def filling_disk(path, write):
        if Path(path).name == "final.json":
            finals.append(path)
            if len(finals) > 2:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, write)

    # The project's one writer: every file of a run goes through it.
    monkeypatch.setattr(storage, "atomic_write", filling_disk)
    # In this process (--workers 0), so the patched writer is the one the jobs use.
    code, out, err = run_in_process(tmp_path, workers=0)
    assert code == EXIT_OUTPUT
    assert "No space left on device" in err
    assert "The 2 jobs finished before are complete on disk" in err and "--resume" in err
    assert len(complete_markers(tmp_path / "run")) == 2
    assert out == ""
    monkeypatch.setattr(storage, "atomic_write", real)
    code, _, err = run_in_process(tmp_path, workers=0, resume=True)
    assert code == EXIT_OK, err
    assert "2 jobs to run, 2 already complete" in err


def test_unwritable_output_directory_is_reported(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    code, _, err = run_in_process(tmp_path, out=blocker / "run")
    assert code == EXIT_OUTPUT
    assert f"cannot write to output directory {blocker / 'run'}" in err
    code, _, err = run_in_process(tmp_path, out=blocker)
    assert code == EXIT_OUTPUT and "is not a directory" in err


@pytest.mark.parametrize("content", ["", "{", '{"format": "something-else"}'])
def test_foreign_manifest_is_refused(tmp_path, content):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.json").write_text(content)
    code, _, err = run_in_process(tmp_path, resume=True)
    assert code == 2 and "choose another --run" in err


def test_another_package_version_is_refused(tmp_path):
    code, _, err = run_in_process(tmp_path, methods=("greedy",), seeds=1)
    assert code == EXIT_OK, err
    manifest = tmp_path / "run" / "run.json"
    data = json.loads(manifest.read_text())
    manifest.write_text(json.dumps({**data, "hrgl_bench_version": "0.0.1"}))
    code, _, err = run_in_process(tmp_path, methods=("greedy",), seeds=1, resume=True)
    assert code == 2
    assert "made by hrgl-bench 0.0.1" in err and "not mixed" in err


def test_non_run_directory_is_refused(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "notes.txt").write_text("mine")
    code, _, err = run_in_process(tmp_path)
    assert code == 2 and "not an hrgl-bench run directory" in err
