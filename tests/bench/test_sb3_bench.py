"""`hrgl-bench bench sb3`: the SB3 adapter's rate against the batched core's, measured in one run."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3", reason="the sb3 extra is not installed (pip install 'hrgl-bench[sb3]')")

from hrgl_bench.bench.sb3 import adapter_rate, format_adapter_rates  # noqa: E402
from hrgl_bench.cli import main  # noqa: E402


def test_the_adapter_and_the_core_are_measured_side_by_side():
    rate = adapter_rate("urban", 8, seconds=0.2, rounds=2)
    assert rate.core_steps_per_s > 0 and rate.same_step_steps_per_s > 0 and rate.adapter_steps_per_s > 0
    assert rate.ratio == rate.adapter_steps_per_s / rate.core_steps_per_s
    table = format_adapter_rates([rate])
    assert "| adapter / core |" in table and "| urban | 8 |" in table


def test_bench_sb3_prints_the_table(capsys):
    assert main(["bench", "sb3", "--sizes", "4", "--seconds", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "| map | N | batched core env-steps/s | core, same-step restart | SB3 adapter | adapter / core |" in out
