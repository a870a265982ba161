"""The evaluation units of the tiny run: every unit plays its episodes, paired across the grid and MuJoCo."""

import io

from hrgl_bench.transfer.evaluate import evaluate_units
from tests.transfer.helpers import EPISODES


def test_every_unit_played_paired_episodes(report):
    keys = sorted(r.unit.key for r in report.units)
    # 2 jobs x 2 seeds: grid + discrete + subgoal + 2 variants (every method flies in both modes).
    assert len(keys) == 2 * (1 + 1 + 1 + 2) * 2
    for result in report.units:
        assert len(result.records) == EPISODES
        assert result.unit.episode_seed == 50_000 + result.unit.job.seed
    grid = next(r for r in report.units if r.unit.env == "grid" and r.unit.job.method == "greedy")
    flown = next(r for r in report.units if r.unit.key[:2] == grid.unit.key[:2] and r.unit.key[2] == grid.unit.key[2]
                 and r.unit.env == "mujoco" and r.unit.variant == "nominal")
    # Same episodes: the starts and batteries are drawn alike. On the grid every action costs one unit, so an
    # episode's budget is its steps plus the battery left, drawn from the suite's battery_range.
    assert all(12 <= r["steps"] + r["battery"] <= 14 for r in grid.records)
    # The undisturbed flight of the same planner on the same episodes covers exactly what the grid did, and
    # covers something (so the comparison is not of two empty episodes).
    assert [r["coverage"] for r in flown.records] == [r["coverage"] for r in grid.records]
    assert all(r["coverage"] > 0 for r in grid.records)


def test_units_played_in_a_worker_process_match_this_process(report):
    # The runner's pool (one spawned worker) plays the same episodes as the in-process evaluation did.
    units = [r for r in report.units if r.unit.job.method == "greedy" and r.unit.job.seed == 0
             and r.unit.variant == "nominal"]
    assert {r.unit.env for r in units} == {"grid", "mujoco"}
    again = evaluate_units([r.unit for r in units], 1, io.StringIO())
    assert [r.unit for r in again] == [r.unit for r in units]
    assert [r.records for r in again] == [r.records for r in units]
