"""scripts/compare_speed.py: two checkouts measured alternately in one run, the table built from what was measured."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "compare_speed.py"


def _script():
    spec = importlib.util.spec_from_file_location("compare_speed", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_table_gives_medians_and_the_median_of_per_round_ratios():
    script = _script()
    rates = {("m", "other:native"): [100.0, 200.0, 400.0], ("m", "this:native"): [110.0, 180.0, 480.0]}
    # Medians 200 and 180; the per-round ratios are 1.1, 0.9 and 1.2, so their median is 1.10 (not 180 / 200).
    assert script.table_row("m", rates, ["other:native", "this:native"]) == "| m | 200 | 180 | 1.10 |"


def test_a_checkout_compared_with_itself_runs_end_to_end(capsys):
    script = _script()
    assert script.main([str(SCRIPT.parents[1]), "--rounds", "1", "--what", "batched", "--seconds", "0.2"]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("| urban N=1024 |"))
    other, this, ratio = (cell.strip() for cell in row.strip("|").split("|")[1:])
    assert float(other.replace(",", "")) > 0 and float(this.replace(",", "")) > 0 and float(ratio) > 0


def test_bad_input_is_refused_in_one_line(tmp_path):
    script = _script()
    with pytest.raises(SystemExit, match="is not an hrgl-bench checkout"):
        script.main([str(tmp_path)])
    with pytest.raises(SystemExit, match="--sides item 'mine:native'"):
        script.main([str(SCRIPT.parents[1]), "--sides", "mine:native"])
