"""The follower's obstacle avoidance and precision landing: the filter's rule against hand-computed values, and
flights with a navigation error that hit a building (or miss the pad) without them and do not with them."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from types import SimpleNamespace  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from hrgl_bench.envs.config import Action, task_config_for_map  # noqa: E402
from hrgl_bench.envs.quadrotor.avoidance import (  # noqa: E402
    A_HELD,
    AvoidanceParams,
    building_tops,
    disabled,
    pack_avoidance,
    safe_velocity,
)
from hrgl_bench.envs.quadrotor.config import QuadrotorConfig  # noqa: E402
from hrgl_bench.envs.quadrotor.routes import ROUTE_POINTS  # noqa: E402
from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask  # noqa: E402

# One 10 m building over the middle cell of a 3 x 3 map: its square is x, y in [-5, 5]. Radius 0.5 m and the
# default standoff 0.5 m keep 1 m from it; braking is planned at 3 m/s^2, the push out is 2 /s.
RADIUS = 0.5
KEEP = RADIUS + AvoidanceParams().standoff
LIMIT_2M = max(np.roots([1.0 / (2 * 3.0), 0.3, -2.0]).real)
"""The speed that stops in 2 m flying 0.3 s on (the default lag) and then braking at 3 m/s^2: the positive root of
v^2 / 6 + 0.3 v = 2, about 2.679 m/s."""


def _layer(top: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    tops = np.full((3, 3), -np.inf)
    tops[1, 1] = top
    return pack_avoidance(AvoidanceParams(), SimpleNamespace(shape=(3, 3), cell_size=10.0), RADIUS, 5.0,
                          0.25), tops


def _filtered(p, v, top: float = 10.0, z: float = 4.0, moving=None):
    """The command ``v`` filtered at ``p``, the vehicle moving at ``moving`` (default: as commanded)."""
    a, tops = _layer(top)
    u = v if moving is None else moving
    return safe_velocity(a, tops, p[0], p[1], z, v[0], v[1], u[0], u[1])


def test_a_command_at_a_wall_is_cut_to_what_braking_can_stop():
    # 3 m from the east face, 5 m/s west: the line enters the kept square 2 m on, within the stopping distance
    # 5 * 0.3 + 25/6 m, so the speed toward the wall becomes what stops in those 2 m.
    vx, vy = _filtered((8.0, 0.0), (-5.0, 0.0))
    assert vx == pytest.approx(-LIMIT_2M) and vy == 0.0
    # The tangential part of an oblique command is kept; only the part along the wall's normal is cut.
    vx, vy = _filtered((8.0, 0.0), (-5.0, 2.0))
    assert vx == pytest.approx(-LIMIT_2M) and vy == 2.0


def test_commands_that_pass_or_stop_before_a_building_are_left_alone():
    assert _filtered((-8.0, 6.5), (5.0, 0.0)) == (5.0, 0.0)  # passes 1.5 m north of the roof's edge
    assert _filtered((-5.5, 5.5), (0.0, 5.0)) == (0.0, 5.0)  # moving away, 0.7 m from the corner
    assert _filtered((9.0, 0.0), (-1.0, 0.0)) == (-1.0, 0.0)  # stops 1/6 m later, 4 m from the face


def test_momentum_toward_a_wall_cuts_a_command_that_turns_away_too_late():
    # 3 m east of the east face, 1 m below the kept square's north edge (y = 6), commanded (-4, 3) at a route
    # corner: the command's line crosses x = 6 at y = 6.5, north of the kept square, so alone it is left alone.
    assert _filtered((8.0, 5.0), (-4.0, 3.0)) == (-4.0, 3.0)
    # Flying 5 m/s west, the vehicle's own line enters the kept square 2 m on, within its stopping distance: the
    # westward part of the command is cut to what stops in those 2 m; north is kept.
    vx, vy = _filtered((8.0, 5.0), (-4.0, 3.0), moving=(-5.0, 0.0))
    assert vx == pytest.approx(-LIMIT_2M) and vy == 3.0
    # Momentum that passes the box too (north of the roof's edge) leaves a passing command alone.
    assert _filtered((-8.0, 6.5), (5.0, 0.0), moving=(4.0, 0.5)) == (5.0, 0.0)


def test_inside_the_standoff_the_vehicle_is_pushed_out():
    vx, vy = _filtered((5.5, 0.0), (0.0, 0.0))  # 0.5 m into the 1 m kept: 2 /s times 0.5 m outward
    assert (vx, vy) == (pytest.approx(1.0), 0.0)


def test_a_command_cut_to_a_crawl_marks_the_vehicle_held():
    a, tops = _layer()
    safe_velocity(a, tops, 6.0, 0.0, 4.0, -0.2, 0.0, -0.2, 0.0)  # 1 m off the face, creeping in: cut to 0, held
    assert a[A_HELD] == 1.0
    safe_velocity(a, tops, 6.0, 0.0, 4.0, 0.0, 3.0, 0.0, 3.0)  # along the face: not cut
    assert a[A_HELD] == 0.0
    safe_velocity(a, tops, 8.0, 0.0, 4.0, -5.0, 0.0, -5.0, 0.0)  # cut, but still flying at 2.68 m/s
    assert a[A_HELD] == 0.0


def test_low_roofs_count_only_below_the_skin_and_off_means_unchanged():
    assert _filtered((8.0, 0.0), (-5.0, 0.0), top=2.0, z=4.0) == (-5.0, 0.0)  # roof 2 m below the centre
    assert _filtered((8.0, 0.0), (-5.0, 0.0), top=2.0, z=2.3)[0] == pytest.approx(-LIMIT_2M)
    a, tops = disabled()
    assert safe_velocity(a, tops, 8.0, 0.0, 4.0, -5.0, 0.0, -5.0, 0.0) == (-5.0, 0.0)
    assert not pack_avoidance(AvoidanceParams(enabled=False), SimpleNamespace(shape=(3, 3), cell_size=10.0),
                              RADIUS, 5.0, 0.25).any()


def test_building_tops_follow_the_scene_boxes():
    gmap = QuadrotorCoverageTask(task_config_for_map("urban"), seed=0).map
    tops = building_tops(gmap, 1.0)
    assert np.isneginf(tops[~gmap.obstacle]).all()
    np.testing.assert_array_equal(tops[gmap.obstacle], np.maximum(gmap.heights[gmap.obstacle], 1.0))


def _task(avoid: bool = True, precision_landing: bool = True, mode: str = "discrete") -> QuadrotorCoverageTask:
    quad = QuadrotorConfig(action_mode=mode, avoidance=AvoidanceParams(enabled=avoid),
                           precision_landing=precision_landing)
    task = QuadrotorCoverageTask(task_config_for_map("urban", battery_range=(30, 30)), quad, seed=0)
    task.reset()
    return task


def _west_wall(task: QuadrotorCoverageTask) -> float:
    """x of the nearest building face west of the start cell, on its row (Urban's start pads have one)."""
    row, col = task.cell_of(0)
    blocked = np.flatnonzero(task.map.obstacle[row, :col])
    assert len(blocked), "the start row has a building to the west"
    x_centre, _ = task.frame.cell_to_xy(row, int(blocked[-1]))
    return x_centre + task.map.cell_size / 2


@pytest.mark.parametrize("avoid", [True, False])
def test_a_waypoint_inside_a_building_ends_in_it_only_without_avoidance(avoid):
    task = _task(avoid, mode="waypoint")
    wall = _west_wall(task)
    reach = task.quad.waypoint_reach * task.map.cell_size
    start_x = task.follower.position[0]
    assert start_x - 2 * reach < wall - 1.0 < start_x - reach, "the second waypoint lies inside the building"
    for _ in range(2):  # full reach west, twice: the second flies at the wall at full speed
        if task.step(np.array([[-1.0, 0.0, 0.0]])).terminated.any():
            break
    termination = task.metrics_of(0)["termination"]
    if avoid:
        assert termination == ""
        # Held off the building, the move ends there as arrived, long before its timeout.
        assert task.metrics_of(0)["action_time"] < 0.5 * task.waypoint_ticks * task.tick
        # Stopped outside the airframe's radius from the face, within the standoff's reach of it.
        kept = task.vehicle_radius + task.quad.avoidance.standoff
        assert wall + task.vehicle_radius < task.follower.position[0] < wall + kept + 0.5
    else:
        assert termination == "collision"


def test_nominal_grid_moves_are_the_same_with_and_without_avoidance():
    flights = []
    for avoid in (True, False):
        task = _task(avoid)
        for action in (Action.NORTH, Action.NORTH, Action.WEST, Action.SOUTH, Action.HOVER):
            task.step(np.array([int(action)]))
        flights.append((task.follower.position, task.metrics_of(0)["energy"]))
    np.testing.assert_array_equal(flights[0][0], flights[1][0])
    assert flights[0][1] == flights[1][1]


@pytest.mark.parametrize("precise", [True, False])
def test_precision_landing_touches_down_on_the_pad_not_on_the_estimate(precise):
    task = _task(precision_landing=precise)
    pad = np.array(task.frame.cell_to_xy(*task.cell_of(0)))
    error = np.array([2.0, -1.5, 0.0])
    task.position_error[:] = error
    task.step(np.array([int(Action.LAND)]))
    assert task.metrics_of(0)["termination"] == "landed"
    expected = pad if precise else pad - error[:2]
    np.testing.assert_allclose(task.follower.position[:2], expected, atol=0.25)


def test_a_route_that_touches_down_lands_on_the_pad_too():
    task = _task(mode="route")
    pad = np.array(task.frame.cell_to_xy(*task.cell_of(0)))
    task.position_error[:] = (2.0, -1.5, 0.0)
    land = np.tile(np.array([*pad, 0.0, 0.0]), (ROUTE_POINTS, 1))[None]  # one leg end, on the ground
    task.step(land)
    assert task.metrics_of(0)["termination"] == "landed"
    np.testing.assert_allclose(task.follower.position[:2], pad, atol=0.25)


def _behind_a_face(mode: str) -> QuadrotorCoverageTask:
    """Urban, flown to the free cell (15, 3) whose west neighbour is a building, with a navigation error of one
    cell north: the estimate is (14, 3), whose west neighbour is free on the map, while that move truly ends at
    the building's face."""
    task = _task(mode=mode)
    assert task.cell_of(0) == (17, 5)
    if mode == "discrete":
        for action in (Action.NORTH, Action.NORTH, Action.WEST, Action.WEST):
            task.step(np.array([int(action)]))
    else:
        task.step(_route(task, [(15, 5), (15, 3)]))
    assert task.cell_of(0) == (15, 3) and task.map.obstacle[15, 2] and not task.map.obstacle[14, 2]
    assert int(task.safety_activations[0]) == 0
    task.position_error[:] = (0.0, task.map.cell_size, 0.0)  # north is +y
    task._sense_position()
    assert task.cell_of(0) == (14, 3)
    return task


def _route(task: QuadrotorCoverageTask, cells: list[tuple[int, int]]) -> np.ndarray:
    """A route action stopping at each cell's centre at the flight altitude (the last one repeated)."""
    ends = [(*task.frame.cell_to_xy(*cell), task.quad.altitude, 0.0) for cell in cells]
    ends += [ends[-1]] * (ROUTE_POINTS - len(ends))
    return np.array(ends)[None]


@pytest.mark.parametrize("mode", ["discrete", "route"])
def test_a_move_blocked_where_the_vehicle_truly_is_is_refused_and_holds(mode):
    task = _behind_a_face(mode)
    action = np.array([int(Action.WEST)]) if mode == "discrete" else _route(task, [(14, 2)])
    steps_before = int(task.steps[0])
    result = task.step(action)
    metrics = task.metrics_of(0)
    assert metrics["termination"] == ""
    # Refused as the grid refuses a move into an obstacle: counted, one step, and the cell it set off from.
    assert bool(result.refused[0]) and int(task.safety_activations[0]) == 1
    assert int(task.steps[0]) == steps_before + 1 and task.cell_of(0) == (14, 3)
    # ... after holding for the hold period (held flights used to end at once: 0.03 s, frozen in time).
    assert metrics["action_time"] >= 0.95 * task.hold_ticks * task.tick


def _drifting(task: QuadrotorCoverageTask, speed: float, report_rate: bool) -> None:
    """A tick hook that moves the navigation error east at ``speed`` m/s, writing its rate only if asked."""
    def drift(t: QuadrotorCoverageTask) -> None:
        t.position_error[0] += speed * t.tick
        t.position_error_rate[0] = speed if report_rate else 0.0
    task.tick_hooks.append(drift)


@pytest.mark.parametrize("report_rate", [True, False])
def test_arrival_is_judged_in_the_navigation_frame_under_a_drifting_estimate(report_rate):
    """A vehicle that holds on a drifting estimate is at rest in the navigation frame: it has arrived. Judged by
    its true speed it never has (it trails the drifting target faster than the arrival speed) until the timeout."""
    task = _task()
    # Above the arrival speed (0.25 m/s), and slow enough that the follower trails it within the arrival tolerance
    # (its lag is about 0.8 s of the drift: 0.25 m here; 0.33 m at 0.4 m/s, which no speed rule would let arrive).
    _drifting(task, 0.3, report_rate)
    task.step(np.array([int(Action.NORTH)]))
    action_time = task.metrics_of(0)["action_time"]
    period = task.calibration.step_period
    if report_rate:
        assert action_time < 1.25 * period
    else:
        assert action_time >= 0.99 * task.timeout_ticks * task.tick


@pytest.mark.parametrize("mode", ["discrete", "route"])
def test_precision_landing_centres_over_the_pad_before_it_descends(mode):
    """9.5 m of navigation error east: the vehicle hovers 9.5 m west of the pad it believes it is over. The descent
    starts only over the pad, so it touches down slowly on it (a descent begun off the pad crossed the metres while
    it sank and landed hard in both modes; from 4.5 or 6 m it still landed)."""
    task = _task(mode=mode)
    task.position_error[:] = (9.5, 0.0, 0.0)
    pad = task.frame.cell_to_xy(16, 5)
    north = np.array([int(Action.NORTH)]) if mode == "discrete" else _route(task, [(16, 5)])
    task.step(north)
    assert task.cell_of(0) == (16, 5)
    assert task.follower.position[0] == pytest.approx(pad[0] - 9.5, abs=0.3)
    land = (np.array([int(Action.LAND)]) if mode == "discrete"
            else np.tile(np.array([*pad, 0.0, 0.0]), (ROUTE_POINTS, 1))[None])
    task.step(land)
    assert task.metrics_of(0)["termination"] == "landed"
    np.testing.assert_allclose(task.follower.position[:2], pad, atol=0.25)
