"""The same jobs on Ray (a local instance with 2 CPUs): same results, same directory layout."""

from __future__ import annotations

import json

import pytest

from tests.runner.helpers import cli, complete_markers

pytestmark = pytest.mark.slow  # end-to-end runs: -m "not slow" leaves them out

pytest.importorskip("ray")


def test_ray_executor_gives_the_local_results(smoke_run, tmp_path):
    out = tmp_path / "ray-run"
    # A hang guard, not a speed bound: Ray starts its workers niced, so on a machine whose cores other processes
    # keep busy they wait for all of them (beside a 2-worker run its 4 smoke jobs took 287 s once, over 300 s next).
    proc = cli("run", "--suite", "urban", "--methods", "hrgl,greedy", "--profile", "smoke", "--seeds", "2",
               "--executor", "ray", "--workers", "2", "--quiet", "--no-plots", "--run", str(out), timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "4 jobs to run" in proc.stderr
    assert len(complete_markers(out)) == 4
    ours = {r["method"]: r for r in json.loads((out / "report" / "urban.json").read_text())["rows"]}
    local = {r["method"]: r for r in json.loads((smoke_run.out / "report" / "urban.json").read_text())["rows"]}
    assert set(ours) == {"hrgl", "greedy"}
    for method, row in ours.items():
        assert row == local[method], method
    assert (out / "urban" / "hrgl" / "seed1" / "checkpoint.pt").exists()
