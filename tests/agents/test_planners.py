"""The classical reference planners: shortest paths, the return rule, the sweep's geometry, and safety and
coverage on every shipped map."""

from __future__ import annotations

import numpy as np
import pytest

from hrgl_bench.agents.base import Policy, RandomPolicy
from hrgl_bench.agents.planners import (
    BoustrophedonPlanner,
    GreedyFrontierPlanner,
    count_turns,
    plan_sweep,
)
from hrgl_bench.envs.config import TaskConfig, task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.experiment.evaluate import EpisodeLog, run_episodes
from hrgl_bench.maps.graph import reachable_cells
from hrgl_bench.maps.gridmap import MapError
from hrgl_bench.maps.loader import parse_map_text
from hrgl_bench.maps.shipped import SHIPPED_MAPS, shipped_map_path

PLANNERS = (GreedyFrontierPlanner, BoustrophedonPlanner)


def open_map(height: int, width: int) -> str:
    """Targets everywhere, one landing cell in the top-left corner."""
    rows = ["T" * width for _ in range(height)]
    rows[0] = "L" + rows[0][1:]
    return "\n".join(rows) + "\n"


def with_cells(text: str, char: str, cells: list[tuple[int, int]]) -> str:
    rows = [list(row) for row in text.splitlines()]
    for r, c in cells:
        rows[r][c] = char
    return "\n".join("".join(row) for row in rows) + "\n"


def make_core(text: str, battery: int, num_envs: int = 1, seed: int = 0, **overrides) -> GridCore:
    params = {"battery_range": (battery, battery), "local_size": 5, "global_pool": 3, "allow_hover": False,
              **overrides}
    return GridCore(TaskConfig(map="test", **params), num_envs, seed=seed, gmap=parse_map_text(text))


def play(planner, core: GridCore, episodes: int = 1) -> EpisodeLog:
    return run_episodes(planner, core, episodes, record_trajectories=True)


# --- protocol and plumbing ---------------------------------------------------------------------------------

@pytest.mark.parametrize("planner_cls", PLANNERS)
def test_planners_are_policies(planner_cls):
    assert isinstance(planner_cls(), Policy)


@pytest.mark.parametrize("planner_cls", PLANNERS)
def test_act_before_begin_episodes_is_an_error(planner_cls):
    core = make_core(open_map(5, 5), 20)
    obs = core.reset()
    with pytest.raises(RuntimeError, match="begin_episodes"):
        planner_cls().act(obs, core)


def test_safety_margin_must_not_be_negative():
    with pytest.raises(ValueError, match="safety_margin"):
        GreedyFrontierPlanner(safety_margin=-1)


@pytest.mark.parametrize("planner_cls", PLANNERS)
def test_planners_are_deterministic(planner_cls):
    text = with_cells(open_map(12, 14), "#", [(r, 6) for r in range(2, 10)])
    runs = [play(planner_cls(), make_core(text, 60, num_envs=2, seed=5), episodes=4) for _ in range(2)]
    assert runs[0].trajectories == runs[1].trajectories


# --- the greedy frontier planner ---------------------------------------------------------------------------

# 5 x 12: a 3 x 3 block of targets in the far corner of an otherwise empty field.
FAR_TARGETS = """\
L...........
............
.........TTT
.........TTT
.........TTT
"""


def test_greedy_reaches_a_far_target_region_and_lands():
    core = make_core(FAR_TARGETS, 40)
    log = play(GreedyFrontierPlanner(), core)
    record, path = log.records[0], log.trajectories[0]
    assert record["coverage"] == 1.0
    assert record["landed"] == 1.0 and record["crashed"] == 0.0
    assert record["safety_activations"] == 0
    assert max(c for _, c in path) >= 9  # the whole block is only in view from column 9 on
    assert path[-1] == (0, 0)
    # Out along a shortest path to a cell that sees all nine targets, straight back, and LAND.
    assert record["steps"] == 2 * (2 + 9) + 1  # (2, 9) is the nearest such cell


# 3 x 30 corridor: landing on the left, targets in columns 20-29.
CORRIDOR = "\n".join(["." * 20 + "T" * 10, "L" + "." * 19 + "T" * 10, "." * 20 + "T" * 10]) + "\n"


def test_greedy_turns_back_when_the_battery_only_just_allows_the_return():
    # 44 = 21 out + 21 back + LAND + margin: column 21 (seeing columns 20-23) is the furthest it can afford.
    log = play(GreedyFrontierPlanner(safety_margin=1), make_core(CORRIDOR, 44))
    record, path = log.records[0], log.trajectories[0]
    assert record["landed"] == 1.0 and record["crashed"] == 0.0
    assert max(c for _, c in path) == 21
    assert record["coverage"] == pytest.approx(12 / 30)
    assert record["battery"] == 1


def test_greedy_lands_at_once_when_no_target_is_affordable():
    # Seeing column 20 needs column 18: 18 + 18 + LAND + margin = 38 > 30.
    log = play(GreedyFrontierPlanner(), make_core(CORRIDOR, 30))
    record = log.records[0]
    assert record["landed"] == 1.0 and record["steps"] == 1 and record["coverage"] == 0.0


@pytest.mark.parametrize("planner_cls", PLANNERS)
def test_a_start_with_almost_no_battery_lands_at_once(planner_cls):
    record = play(planner_cls(), make_core(open_map(6, 6), 1)).records[0]
    assert record["landed"] == 1.0 and record["crashed"] == 0.0 and record["steps"] == 1


@pytest.mark.parametrize("planner_cls", PLANNERS)
@pytest.mark.parametrize("margin", [0, 1, 3])
def test_a_short_battery_sends_the_uav_home_in_time(planner_cls, margin):
    # The open 20 x 20 map needs far more than 45 steps to cover, so the battery is what ends the flight.
    log = play(planner_cls(safety_margin=margin), make_core(open_map(20, 20), 45))
    record = log.records[0]
    assert record["landed"] == 1.0 and record["crashed"] == 0.0
    assert record["coverage"] < 1.0
    assert record["battery"] in (margin, margin + 1)
    assert log.trajectories[0][-1] == (0, 0)


@pytest.mark.parametrize("planner_cls", PLANNERS)
def test_max_steps_is_budgeted_like_the_battery(planner_cls):
    # A truncated episode never lands, so 30 steps must include the way home and LAND.
    log = play(planner_cls(), make_core(open_map(20, 20), 200, max_steps=30), episodes=2)
    for record in log.records:
        assert record["landed"] == 1.0 and record["crashed"] == 0.0
        assert record["steps"] <= 30 and record["coverage"] > 0.0


# --- the boustrophedon sweep -------------------------------------------------------------------------------

@pytest.mark.parametrize("half_size", [1, 2])
def test_sweep_lanes_are_one_footprint_apart(half_size):
    gmap = parse_map_text(open_map(15, 20), sensor_half_size=half_size)
    sweep = plan_sweep(gmap, half_size)
    side = 2 * half_size + 1
    # Fewer lanes across the short side: east-west lanes, one per band of `side` rows.
    assert sweep.axis == "rows"
    lane_rows = [sorted({cell // 20 for cell in lane}) for lane in sweep.lanes]
    assert all(len(rows) == 1 for rows in lane_rows)
    centres = [rows[0] for rows in lane_rows]
    assert centres[0] == half_size and np.all(np.diff(centres) == side)
    for lane in sweep.lanes:
        cols = [cell % 20 for cell in lane]
        steps = np.diff(cols)
        assert cols[0] == half_size and np.all(steps[:-1] == side)
        # The last tile may be narrower: its waypoint is nearer, and it is still visited.
        assert 1 <= steps[-1] <= side and cols[-1] >= 20 - side


def test_sweep_runs_along_the_long_side():
    sweep = plan_sweep(parse_map_text(open_map(20, 15)), 2)
    assert sweep.axis == "cols"
    assert [sorted({cell % 15 for cell in lane}) for lane in sweep.lanes] == [[2], [7], [12]]


def test_boustrophedon_flies_the_serpentine_on_an_open_map():
    log = play(BoustrophedonPlanner(), make_core(open_map(15, 20), 120))
    record, path = log.records[0], log.trajectories[0]
    assert record["coverage"] == 1.0 and record["landed"] == 1.0
    lane0 = [(2, c) for c in range(2, 18)]
    down1 = [(r, 17) for r in range(3, 8)]
    lane1 = [(7, c) for c in range(16, 1, -1)]
    down2 = [(r, 2) for r in range(8, 13)]
    lane2 = [(12, c) for c in range(3, 18)]
    sweep = lane0 + down1 + lane1 + down2 + lane2
    assert path[4:4 + len(sweep)] == sweep
    # 4 steps to the first waypoint, the sweep, 29 steps home and LAND.
    assert record["steps"] == 4 + len(sweep) - 1 + 29 + 1


# 10 x 25, targets everywhere: a wall across the first lane (column 10, rows 0-3) and a building over
# the centre (7, 17) of a second-lane tile.
WALL = (with_cells(with_cells(open_map(10, 25), "#", [(r, 10) for r in range(4)]), "#",
                   [(r, c) for r in range(6, 9) for c in range(16, 19)]))


def test_sweep_waypoints_avoid_obstacles_and_count_the_detours_as_turns():
    gmap = parse_map_text(WALL)
    sweep = plan_sweep(gmap, 2)
    assert sweep.axis == "rows"
    first, second = ([divmod(cell, 25) for cell in lane] for lane in sweep.lanes)
    # The wall sits on a tile edge: lane 0 keeps its tile centres.
    assert first == [(2, 2), (2, 7), (2, 12), (2, 17), (2, 22)]
    # The building's tile trades its blocked centre (7, 17) for the nearest in-tile cell seeing the most.
    assert second == [(7, 2), (7, 7), (7, 12), (5, 17), (7, 22)]
    waypoints = [cell for lane in sweep.lanes for cell in lane]
    assert not gmap.blocked.reshape(-1)[waypoints].any() and reachable_cells(gmap).reshape(-1)[waypoints].all()
    # One U-turn, a jog through the gap in the wall, and a jog up to (5, 17) and back down.
    assert sweep.turns == count_turns(sweep.lanes, gmap.blocked, "rows") == 2 + 2 + 2 * 2


def test_a_thorough_sweep_surrounds_a_building_with_viewpoints():
    sweep = plan_sweep(parse_map_text(WALL), 2, viewpoints_per_tile=None)
    second = [divmod(cell, 25) for cell in sweep.lanes[1]]
    around = [cell for cell in second if 15 <= cell[1] <= 19]
    assert (7, 17) not in second and len(around) == 4
    assert {(r < 6, r > 8, c < 16, c > 18) for r, c in around} == {
        (True, False, False, False), (False, True, False, False), (False, False, True, False),
        (False, False, False, True)}


@pytest.mark.parametrize(("viewpoints", "least_coverage"), [(1, 0.99), (None, 1.0)])
def test_boustrophedon_detours_around_obstacles(viewpoints, least_coverage):
    log = play(BoustrophedonPlanner(viewpoints_per_tile=viewpoints), make_core(WALL, 150))
    record, path = log.records[0], log.trajectories[0]
    assert record["landed"] == 1.0 and record["crashed"] == 0.0
    assert record["safety_activations"] == 0
    assert (4, 10) in path  # the only way past the wall within the first lane's band
    assert record["coverage"] >= least_coverage


def test_viewpoints_per_tile_must_be_positive():
    with pytest.raises(ValueError, match="viewpoints_per_tile"):
        BoustrophedonPlanner(viewpoints_per_tile=0)


# Two halves cut apart by a wall, one landing cell in each: half the sweep is out of reach from either.
SPLIT = """\
L....#....L
.....#.....
..T..#..T..
.....#.....
T....#....T
"""


def test_a_map_split_between_landing_zones_is_refused():
    # Planners used to be tested for staying in their start's part of such a map; issue 11 makes the map
    # invalid (a UAV starting in one part could never reach the other's cells), so no episode can start there.
    with pytest.raises(MapError, match=r"landing zones lie in 2 parts .*\(0, 0\).*\(0, 10\)"):
        make_core(SPLIT, 40, num_envs=2, seed=0)


# --- every shipped map -------------------------------------------------------------------------------------

def shipped(name: str) -> str:
    # A missing shipped map is a packaging break: fail, never skip.
    assert shipped_map_path(name).exists(), f"the shipped map file {shipped_map_path(name)} is missing"
    return name


@pytest.mark.parametrize("name", SHIPPED_MAPS)
@pytest.mark.parametrize("planner_cls", PLANNERS)
def test_planners_always_land_and_beat_random_on_shipped_maps(name, planner_cls):
    shipped(name)
    registered = task_config_for_map(name).battery_range
    tight = (max(registered[0] // 4, 1), max(registered[0] // 2, 1))
    coverage = []
    for battery_range in (registered, tight):
        for seed, hover in ((0, False), (1, True)):
            core = GridCore(task_config_for_map(name, battery_range=battery_range, allow_hover=hover), 4, seed=seed)
            log = run_episodes(planner_cls(), core, 4)
            assert log.column("crashed").sum() == 0, (battery_range, seed, hover)
            assert log.column("landed").all(), (battery_range, seed, hover)
            if battery_range == registered:
                coverage.extend(log.column("coverage"))
    random_log = run_episodes(RandomPolicy(0), GridCore(task_config_for_map(name), 4, seed=0), 8)
    assert np.mean(coverage) > random_log.mean("coverage") + 0.2


@pytest.mark.parametrize("planner_cls", PLANNERS)
def test_planners_follow_per_episode_random_targets(planner_cls):
    name = shipped("urban")
    core = GridCore(task_config_for_map(name, random_targets=True), 3, seed=2)
    log = run_episodes(planner_cls(), core, 6)
    assert log.column("landed").all() and not log.column("crashed").any()
    assert log.mean("coverage") > 0.5
