"""The return rule on the energy actually spent, and routes flown through the waypoint follower."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from hrgl_bench.envs.config import Action, TaskConfig, task_config_for_map  # noqa: E402
from hrgl_bench.envs.quadrotor.config import QuadrotorConfig  # noqa: E402
from hrgl_bench.envs.quadrotor.disturbances import MassScale, apply_disturbances  # noqa: E402
from hrgl_bench.envs.quadrotor.energy import EnduranceEstimate, FlightCalibration, heading_of  # noqa: E402
from hrgl_bench.envs.quadrotor.routes import ROUTE_POINTS, Clearance, plan_route  # noqa: E402
from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask  # noqa: E402
from hrgl_bench.maps.graph import map_graph, shortest_path  # noqa: E402
from hrgl_bench.maps.loader import parse_map_text  # noqa: E402

# A nominal vehicle in round numbers: a 10 m move in 4 s costs 600 J, a 4 s hover 500 J, so the prior's rates are
# 10 J/m and 125 J/s and its seconds per metre 0.4.
ROUND = FlightCalibration(step_period=4.0, move_energy=600.0, hover_energy=500.0, land_time=3.0, land_energy=300.0)


def test_the_prior_prices_a_move_at_the_calibrated_move():
    estimate = EnduranceEstimate(10.0, ROUND)
    assert estimate.rates() == pytest.approx((10.0, 125.0))
    assert estimate.seconds_per_metre == pytest.approx(0.4)
    assert estimate.move_energy() == pytest.approx(600.0)
    # Undisturbed: no reserve, the budget is the energy over a move.
    assert estimate.moves_left(6000.0, moves_home=5, reserve=1.0) == pytest.approx(10.0)


def test_a_slow_flight_prices_moves_higher_and_keeps_a_reserve_for_the_way_home():
    estimate = EnduranceEstimate(10.0, ROUND)
    # A move against the wind: 10 m in 8 s, at the nominal rates (100 J + 1000 J). The rates stay; the seconds per
    # metre become (2 * 4 + 8) / (2 * 10 + 10) = 0.5333.
    estimate.record(10.0, 8.0, 1100.0)
    estimate.record(0.0, 4.0, 500.0)  # a hover is not a moving sample
    assert estimate.rates() == pytest.approx((10.0, 125.0))
    assert estimate.seconds_per_metre == pytest.approx(16.0 / 30.0)
    cost = 100.0 + 125.0 * 16.0 / 30.0 * 10.0  # 766.67 J a move
    assert estimate.move_energy() == pytest.approx(cost)
    # 10 moves of energy at that cost, less the reserve: 5 moves home, each with its 166.67 J excess once more, and
    # once what the 1100 J move cost beyond that price of 933.33 J (more than 5% beyond it).
    assert estimate.worst_move == pytest.approx(1100.0)
    assert estimate.moves_left(7666.67, moves_home=5, reserve=1.0) == pytest.approx(
        7666.67 / cost - (5 * (cost - 600.0) + (1100.0 - 933.33)) / cost, abs=1e-4)
    # Without the per-move reserve a move home is priced at the cost itself; the dear move is kept beyond it.
    assert estimate.moves_left(7666.67, moves_home=5, reserve=0.0) == pytest.approx(
        10.0 - (1100.0 - cost) / cost, abs=1e-3)


def test_a_head_wind_prices_the_way_home_at_the_slowest_sector():
    estimate = EnduranceEstimate(10.0, ROUND)
    # East in 12 s, west in 4 s (nominal rates): overall (8 + 16) / (20 + 20) = 0.6 s/m, east (8 + 12) / 30 = 0.667.
    estimate.record(10.0, 12.0, 100.0 + 125.0 * 12.0, heading=heading_of(10.0, 0.0))
    estimate.record(10.0, 4.0, 600.0, heading=heading_of(-10.0, 0.5))
    assert estimate.seconds_per_metre == pytest.approx(0.6)
    assert estimate.slowest_seconds_per_metre == pytest.approx(20.0 / 30.0)
    cost = 100.0 + 125.0 * 6.0  # 850 J an average move
    home = 100.0 + 125.0 * 20.0 / 3.0  # 933.3 J a move at the east sector's pace
    assert estimate.move_energy() == pytest.approx(cost)
    # Each of 4 moves home costs what it costs beyond an average move, and its excess over 600 J once more; the
    # 1600 J east move is kept once beyond that price.
    price = home + (home - 600.0)
    assert estimate.moves_left(8500.0, moves_home=4, reserve=1.0) == pytest.approx(
        10.0 - (4 * (price - cost) + (1600.0 - price)) / cost)


def test_one_dear_move_is_kept_once_and_normal_spread_not_at_all():
    estimate = EnduranceEstimate(10.0, ROUND)
    estimate.record(10.0, 4.0, 620.0)  # 3.3% over the calibrated move: within the tolerance, no reserve
    estimate.record(10.0, 4.0, 580.0)
    assert estimate.worst_move == pytest.approx(620.0)
    assert estimate.moves_left(6000.0, moves_home=5, reserve=1.0) == pytest.approx(10.0)
    # A gust: one 15 m leg (a move that overshot, a route's part) at 1500 J, 1000 J a cell of travel. The fit's rates
    # move too, so compare with the rule spelled out: the moves home at their price, and 1000 J less that price once.
    estimate.record(15.0, 6.0, 1500.0)
    assert estimate.worst_move == pytest.approx(1000.0)
    cost = estimate.move_energy()
    price = estimate.move_energy(estimate.slowest_seconds_per_metre)
    price += max(price - 600.0, 0.0)
    assert 1.05 * price < 1000.0
    assert estimate.moves_left(6000.0, moves_home=5, reserve=1.0) == pytest.approx(
        6000.0 / cost - (5 * (price - cost) + (1000.0 - price)) / cost)
    estimate.reset()
    assert estimate.worst_move == 600.0


def test_a_spread_of_move_costs_keeps_deviations_for_each_move_home():
    estimate = EnduranceEstimate(10.0, ROUND)
    for joules in (600.0, 620.0):  # normal flight: a spread of 14.1 J, within 5% of a 600 J price
        estimate.record(10.0, 4.0, joules)
    assert estimate.move_spread == pytest.approx(np.std([600.0, 620.0], ddof=1))
    assert estimate.moves_left(6000.0, moves_home=4, reserve=0.0, spread=2.0) == pytest.approx(
        estimate.moves_left(6000.0, moves_home=4, reserve=0.0))
    # Gusty moves, each 10 m in 4 s: 600, 620, 500, 700, 600 J. Their sample deviation is 70.7 J; beyond 5% of the
    # price that is 40.6 J, kept twice for each of the 4 moves home (correlated moves: the deviations add, where
    # independent ones would keep only sqrt(4) = 2 times as much). The price is the fit's cost, no slow sector: with
    # only two design points, (10 m, 4 s) and the hovers' (0 m, 4 s), the fit passes through each point's mean
    # joules, so a move costs (2 * 600 + 3020) / 7 = 602.86 J.
    for joules in (500.0, 700.0, 600.0):
        estimate.record(10.0, 4.0, joules)
    sd = np.std([600.0, 620.0, 500.0, 700.0, 600.0], ddof=1)
    assert estimate.move_spread == pytest.approx(sd)
    cost = estimate.move_energy()
    assert cost == pytest.approx(4220.0 / 7.0)
    dear = 700.0 - cost  # the 700 J move, beyond 5% of the price, kept once
    kept = 2.0 * (sd - 0.05 * cost) * 4.0 + dear
    assert estimate.moves_left(6000.0, moves_home=4, reserve=0.0, spread=2.0) == pytest.approx(
        6000.0 / cost - kept / cost)


def test_a_costlier_flight_is_fitted_per_metre_and_per_second():
    estimate = EnduranceEstimate(10.0, ROUND)
    # A heavier vehicle: 20 J/m and 160 J/s; after many samples the fit has all but forgotten the prior.
    for _ in range(500):
        estimate.record(10.0, 4.0, 20.0 * 10 + 160.0 * 4)
        estimate.record(0.0, 4.0, 160.0 * 4)
    per_metre, per_second = estimate.rates()
    assert per_metre == pytest.approx(20.0, rel=0.01) and per_second == pytest.approx(160.0, rel=0.01)
    with pytest.raises(ValueError, match="metres, seconds, joules >= 0, got -1.0"):
        estimate.record(-1.0, 1.0, 1.0)


def _flown(disturbances=()) -> QuadrotorCoverageTask:
    task = QuadrotorCoverageTask(task_config_for_map("urban", battery_range=(60, 60)), seed=0)
    apply_disturbances(task, disturbances, 3)
    task.reset()
    for action in (Action.NORTH, Action.NORTH, Action.HOVER, Action.SOUTH, Action.SOUTH) * 2:
        task.step(np.array([int(action)]))
    return task


def test_the_budget_is_the_grids_in_undisturbed_flight_and_shrinks_with_the_energy_spent():
    nominal = _flown()
    assert nominal.budget()[0] == 60 - 10
    heavy = _flown([MassScale(1.2)])
    # About 28% more power (rotor power goes as mass^1.5); after 10 actions the prior's two moves and two hovers
    # still hold the estimate back a little. The energy left affords far fewer moves than the grid's 50.
    energy_moves = heavy.battery[0] * heavy.unit_energy / heavy.endurance.move_energy()
    assert heavy.endurance.move_energy() > 1.15 * nominal.endurance.move_energy()
    assert heavy.budget()[0] < energy_moves < 0.85 * 50
    assert heavy.action_masks().shape == (1, 6)


@pytest.mark.parametrize("precise", [True, False])
def test_position_noise_keeps_the_precision_landings_centring_hop_in_the_budget(precise):
    """The hop, 3 sd over the cell (2 m sd, 10 m cells: 0.6 cells), is kept whole at a move home's price, on top of
    the moves the masks count; without precision landing there is no hop to keep."""
    from hrgl_bench.envs.quadrotor.disturbances import PositionNoise
    task = QuadrotorCoverageTask(task_config_for_map("urban", battery_range=(30, 30)),
                                 QuadrotorConfig(precision_landing=precise), seed=0)
    apply_disturbances(task, [PositionNoise(0.2)], seed=0)
    task.reset()
    assert task.navigation_sd == pytest.approx(2.0)
    for action in (Action.NORTH, Action.NORTH, Action.WEST):
        task.step(np.array([int(action)]))
    home = float(task.masker.home_dist[int(task.pos[0])]) + 1.0
    estimate, quad = task.endurance, task.quad

    def moves_left(joules: float, moves_home: float) -> float:
        return estimate.moves_left(joules, moves_home, quad.return_reserve, quad.return_spread)

    # Energy for 20.5 moves with the hop kept (moves_left is linear in the joules): 21 or more without it.
    joules = (20.5 + 0.6 - moves_left(0.0, home + 0.6)) * estimate.move_energy()
    assert np.floor(moves_left(joules, home)) == 21
    task.battery[0] = joules / task.unit_energy
    assert task.budget()[0] == (20 if precise else 21)


# An L-shaped corridor of 10 m cells between 20 m buildings, targets along it (rows 0-3, cols 0-4).
L_MAP = "name: l\ncell_size: 10\n---\nLTTTT\n2222T\n2222T\n2222T\n"


def _route_task() -> QuadrotorCoverageTask:
    gmap = parse_map_text(L_MAP, validate=False)
    task = QuadrotorCoverageTask(TaskConfig(map="l", battery_range=(40, 40), global_pool=2, sensor_half_size=0),
                                 QuadrotorConfig(action_mode="route"), seed=0, gmap=gmap)
    task.reset()
    return task


def _fly_route(pass_corners: bool) -> QuadrotorCoverageTask:
    task = _route_task()
    gmap = task.map
    path = shortest_path(map_graph(gmap), gmap.index_of(0, 0), gmap.index_of(3, 4))
    route = plan_route(path, Clearance.for_map(gmap, task.vehicle_radius))
    action = route.action(task.quad.altitude)
    if not pass_corners:
        action[:, 3] = 0.0
    task.step(action[None])
    return task


def test_a_route_rounds_its_corner_counts_its_cells_and_sees_on_the_way():
    rounded, stopped = _fly_route(True), _fly_route(False)
    for task in (rounded, stopped):
        m = task.metrics_of(0)
        assert m["termination"] == "" and not m["crashed"]
        assert task.map.cell_of(int(task.pos[0])) == (3, 4)
        assert m["steps"] == 7  # the 7 cells the route entered, as the grid's 7 moves
        assert task.coverage.covered[0] == 7  # every target of the corridor, seen on the way (footprint 1 cell)
    # Not stopping at the corner saves time: two legs of 40 m and 30 m at up to 5 m/s.
    assert rounded.metrics_of(0)["flight_time"] < stopped.metrics_of(0)["flight_time"] - 1.0
    assert rounded.distance_flown < stopped.distance_flown


def test_bad_route_actions_are_refused():
    task = _route_task()
    with pytest.raises(ValueError, match=r"route actions have shape \(16, 4\)"):
        task.step(np.zeros((1, 3, 4)))
    bad = np.zeros((1, ROUTE_POINTS, 4))
    bad[0, 2, 3] = -1.0
    with pytest.raises(ValueError, match="pass radii must be >= 0"):
        task.step(bad)
    bad[0, 2, 3] = np.nan
    with pytest.raises(ValueError, match="NaN or inf"):
        task.step(bad)
