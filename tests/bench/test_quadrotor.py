"""`hrgl-bench bench quadrotor`: the physics-rate benchmark reports its rates; a bad control period is one line."""

from __future__ import annotations

import pytest

from hrgl_bench.bench.quadrotor import format_quadrotor_rates, measure_map
from hrgl_bench.cli import main
from hrgl_bench.envs.quadrotor.config import QuadrotorConfig


def test_benchmark_reports_rates():
    rate = measure_map("urban", seconds=0.05, quadrotor=QuadrotorConfig(control_period=2))
    # No ordering between env and raw is asserted: at this size they differ by less than the machine's noise.
    assert rate.raw_steps_per_s > 0 and rate.env_real_time > 0 and rate.raw_batched_step > 0
    assert rate.control_period == 2
    table = format_quadrotor_rates([rate])
    assert "| urban |" in table and "controller every 2 physics steps" in table


def test_benchmark_cli_rejects_a_bad_control_period(capsys):
    with pytest.raises(SystemExit) as exited:
        main(["bench", "quadrotor", "--maps", "urban", "--control-period", "0"])
    assert exited.value.code == 2
    assert "--control-period: expected an integer >= 1, got 0" in capsys.readouterr().err
