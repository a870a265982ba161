"""The tiny run and its transfer report, made once for every transfer test."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import io  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from hrgl_bench.runner.run import RunOptions, run_benchmark  # noqa: E402
from hrgl_bench.transfer.run import TransferOptions, run_transfer  # noqa: E402
from tests.transfer.helpers import EPISODES, SUITE  # noqa: E402


@pytest.fixture(scope="package")
def tiny_run(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("transfer")
    suites = root / "suites"
    suites.mkdir()
    (suites / "tiny.toml").write_text(SUITE)
    out = root / "run"
    code = run_benchmark(RunOptions(suites=("tiny",), profile="smoke", workers=0, out=out, quiet=True, plots=False,
                                    suite_dirs=(suites,)), io.StringIO(), io.StringIO())
    assert code == 0
    return out, suites


@pytest.fixture(scope="package")
def report(tiny_run):
    out, suites = tiny_run
    options = TransferOptions(suites=("tiny",), out=out, episodes=EPISODES, modes=("discrete", "subgoal"),
                              variants=("wind", "noise"), workers=0, suite_dirs=(suites,))
    return run_transfer(options, io.StringIO())
