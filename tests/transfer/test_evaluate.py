"""The evaluation units of the tiny run: every unit plays its episodes, paired across the grid and MuJoCo."""

from tests.transfer.helpers import EPISODES


def test_every_unit_played_paired_episodes(report):
    keys = sorted(r.unit.key for r in report.units)
    # 2 jobs x 2 seeds: grid + discrete + 2 variants, and subgoal for hrl.
    assert len(keys) == 2 * (1 + 1 + 2) * 2 + 2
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
