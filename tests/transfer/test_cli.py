"""The transfer command's exit codes and ``run --transfer``."""

import io
import shutil

from hrgl_bench.cli import build_parser
from hrgl_bench.transfer.cli import run_after_benchmark, transfer_command
from hrgl_bench.transfer.run import TransferOptions


def test_transfer_command_reports_bad_input(tiny_run):
    out, suites = tiny_run
    err = io.StringIO()
    code = transfer_command(TransferOptions(suites=("tiny",), out=out, methods=("hrgl",), workers=0,
                                            suite_dirs=(suites,)), io.StringIO(), err)
    assert code == 2 and "unknown method 'hrgl' for suite 'tiny' (it has: hrl, greedy)" in err.getvalue()
    err = io.StringIO()
    assert transfer_command(TransferOptions(suites=("nosuch",), out=out, workers=0, suite_dirs=(suites,)),
                            io.StringIO(), err) == 2
    assert "unknown suite 'nosuch'" in err.getvalue()
    err = io.StringIO()
    assert transfer_command(TransferOptions(suites=("tiny",), out=out.parent / "empty", workers=0,
                                            suite_dirs=(suites,)), io.StringIO(), err) == 2
    assert "not an hrgl-bench run directory" in err.getvalue()


def test_run_transfer_switch_evaluates_the_finished_run(tiny_run, monkeypatch, tmp_path):
    source, suites = tiny_run
    out = shutil.copytree(source, tmp_path / "run")  # this run's transfer files must not replace the fixture's
    monkeypatch.setenv("HRGL_BENCH_SUITES", str(suites))
    args = build_parser().parse_args(["run", "--suite", "tiny", "--profile", "smoke", "--out", str(out), "--workers",
                                      "0", "--transfer", "--transfer-episodes", "1", "--transfer-variants", "none",
                                      "--methods", "greedy"])
    printed, err = io.StringIO(), io.StringIO()
    assert run_after_benchmark(args, printed, err) == 0, err.getvalue()
    assert "### tiny: grid to MuJoCo transfer" in printed.getvalue()
    assert "| Greedy frontier | discrete | 2 |" in printed.getvalue()
    assert "4 evaluations of 1 episodes" in err.getvalue()
