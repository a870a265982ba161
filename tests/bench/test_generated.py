"""``bench generated``: its steps take only allowed actions, it measures both maps in every repeat, and a size it
cannot measure is refused in one line. How long anything takes is the benchmark's output, never checked here."""

from __future__ import annotations

import numpy as np
import pytest

from hrgl_bench.bench.generated import (
    PARTS,
    format_generated_benchmark,
    random_valid_steps,
    run_generated_benchmark,
)
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore


def test_random_valid_steps_take_only_allowed_actions_and_every_one_of_them(monkeypatch) -> None:
    core = GridCore(TaskConfig(map="generated:24x24:seed=101"), 8, seed=0)
    core.reset()
    real_step = GridCore.step
    taken = np.zeros(core.num_actions, dtype=np.int64)

    def checked_step(self, actions, active=None, *, checked=False):
        allowed = self.action_masks()
        assert allowed[np.arange(self.num_envs), actions].all()
        np.add.at(taken, actions, 1)
        return real_step(self, actions, active, checked=checked)

    monkeypatch.setattr(GridCore, "step", checked_step)
    random_valid_steps(core, 200)
    assert taken.sum() == 8 * 200
    assert (taken > 0).all(), "every action is drawn at some point"


def test_each_repeat_measures_the_generated_map_and_the_reference() -> None:
    result = run_generated_benchmark(16, 3, 2, 5, 2)
    names = list(result["runs"])
    assert names == ["generated:16x16:seed=3", "text city 16x16 (reference)"]
    for runs in result["runs"].values():
        assert len(runs) == 2
        for r in runs:
            assert r["shape"] == [16, 16] and all(r[part] >= 0 for part in PARTS)
            assert r["total_s"] == pytest.approx(sum(r[part] for part in PARTS))
    table = format_generated_benchmark(result)
    assert "| generated:16x16:seed=3 |" in table and "| text city 16x16 (reference) |" in table
    assert "generated / reference (median totals):" in table.splitlines()[-1]


@pytest.mark.parametrize("size", [1, 7])
def test_a_size_too_small_to_measure_is_refused(size: int) -> None:
    with pytest.raises(ValueError, match=f"must be at least 8 .*got {size}$"):
        run_generated_benchmark(size, 0, 1, 1, 1)
