"""Subgoal mode: a hierarchy's subgoals, or any other policy's next moves, flown as routes by the waypoint low
level, and what it refuses."""

import numpy as np
import pytest

from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.quadrotor.routes import ROUTE_POINTS, Clearance, plan_route, turns
from hrgl_bench.transfer.evaluate import make_task, play_episodes
from hrgl_bench.transfer.lowlevel import LEARNED, SHORTEST, RolloutRoutePolicy, SubgoalRoutePolicy
from hrgl_bench.transfer.terms import TransferError


def scripted_high_level(agent, goals):
    """A high level that picks ``goals`` (subgoal indices) in turn and then returns to land (a trained one decides
    the same way, by Q)."""
    choices = iter(goals)
    land = agent.subgoals.land_action

    def act(obs, explore, mask=None, bias=None):
        return np.full(len(obs["battery"]), next(choices, land), dtype=np.int64)

    agent.high.act = act


def test_subgoal_mode_flies_round_the_buildings_to_a_subgoal_and_lands():
    config = task_config_for_map("urban", battery_range=(60, 60))
    agent = build_agent("hrl", method_config("hrl", {"low_level": "planned"}, 0), config, 0)
    policy = SubgoalRoutePolicy(agent, horizon=40)  # one route to the subgoal, 16 cells off
    task = make_task("mujoco", config, "subgoal", "nominal", 7)
    scripted_high_level(agent, [0])
    cells, actions = [], []

    def record(t, a, s):
        cells.append(int(t.pos[0]))
        actions.append(a)

    play_episodes(policy, task, 1, on_step=record)
    metrics = task.metrics_of(0)
    subgoal = int(agent.subgoals.cells[0])
    assert subgoal in cells, "the vehicle flew to the subgoal"
    assert metrics["termination"] == "landed" and metrics["landed"] and not metrics["crashed"]
    assert bool(task.map.landing.flat[cells[-1]])
    # After the reset's entry (None), three actions: the route out, the route home, the descent; each route counts
    # the cells it entered.
    assert actions[0] is None and len(actions) == 4
    assert actions[-1][0].shape == (ROUTE_POINTS, 4) and (actions[-1][0][:, 2] == 0).all()
    assert metrics["steps"] > 16 + 3
    # The planned low level reaches its subgoal on the grid copy, so both routes came from it.
    assert policy.sources[LEARNED] == 2 and policy.sources[SHORTEST] == 0


def test_a_planned_low_level_flies_its_own_k_moves_toward_a_far_subgoal_as_on_the_grid():
    """A subgoal 16 cells off and the default horizon k = 10: the grid option walks 10 moves of its BFS descent
    and ends short of it; the route flies those same 10 moves (not another shortest path), so after every route the
    vehicle is in the cell the grid episode was in after as many steps."""
    config = task_config_for_map("urban", battery_range=(60, 60))

    def planned_agent():
        agent = build_agent("hrl", method_config("hrl", {"low_level": "planned"}, 0), config, 0)
        scripted_high_level(agent, [0, 0])
        return agent

    grid = make_task("grid", config, "discrete", "nominal", 7)
    trajectory = []
    play_episodes(planned_agent(), grid, 1, on_step=lambda t, a, s: trajectory.append(int(t.pos[0])))
    policy = SubgoalRoutePolicy(planned_agent())
    assert policy.horizon == 10
    task = make_task("mujoco", config, "subgoal", "nominal", 7)
    flown = []
    play_episodes(policy, task, 1, on_step=lambda t, a, s: flown.append((int(t.steps[0]), int(t.pos[0]))))
    assert flown[1][0] == 10, "the first route ended after the option's 10 moves, short of the subgoal"
    assert all(trajectory[steps] == pos for steps, pos in flown[:3])
    assert policy.sources[SHORTEST] == 0


def test_subgoal_mode_needs_a_route_task_and_a_hierarchy():
    config = task_config_for_map("urban")
    agent = build_agent("hrl", method_config("hrl", {}, 0), config, 0)
    discrete = make_task("mujoco", config, "discrete", "nominal", 0)
    discrete.reset()
    policy = SubgoalRoutePolicy(agent)
    with pytest.raises(TransferError, match="action_mode='route'"):
        policy.begin_episodes(discrete, np.array([0]))
    with pytest.raises(TransferError, match="needs a hierarchical agent"):
        SubgoalRoutePolicy(build_agent("flat", method_config("flat", {}, 0), config, 0))


def test_a_planner_in_subgoal_mode_flies_its_grid_episode_cell_for_cell():
    """RolloutRoutePolicy: the greedy planner's next k moves, played on a grid copy, flown as one route that keeps
    every turn. Undisturbed, the flight is the grid episode: after each route the vehicle is in the cell the grid
    episode was in after as many steps, and the episode ends landed in as many steps (a route that shortened the
    planner's detours would arrive in fewer steps, elsewhere)."""
    config = task_config_for_map("urban", battery_range=(40, 40))
    grid = make_task("grid", config, "discrete", "nominal", 3)
    trajectory = []
    play_episodes(make_reference_policy("greedy", seed=0), grid, 1,
                  on_step=lambda t, a, s: trajectory.append(int(t.pos[0])))
    policy = RolloutRoutePolicy(make_reference_policy("greedy", seed=0), horizon=6)
    task = make_task("mujoco", config, "subgoal", "nominal", 3)
    flown = []
    play_episodes(policy, task, 1, on_step=lambda t, a, s: flown.append((int(t.steps[0]), int(t.pos[0]))))
    assert len(flown) > 3, "several routes"
    assert all(trajectory[steps] == pos for steps, pos in flown)
    assert flown[-1][0] == len(trajectory) - 1 and task.metrics_of(0)["termination"] == "landed"
    assert grid.metrics_of(0)["landed"]


def test_followed_routes_keep_every_turn_and_stop_where_the_path_doubles_back():
    config = task_config_for_map("urban")
    task = make_task("mujoco", config, "subgoal", "nominal", 0)
    clearance = Clearance.for_map(task.map, task.vehicle_radius)
    free = ~task.map.blocked
    # The first cell with free neighbours east and west.
    row, col = np.argwhere(free[:, 1:-1] & free[:, :-2] & free[:, 2:])[0]
    start = int(row) * task.map.shape[1] + int(col) + 1
    path = np.array([start, start + 1, start, start - 1])  # east one cell, then back west past the start
    assert turns(path).tolist() == [1, 3]
    route = plan_route(path, clearance, follow=True)
    assert route.cells.tolist() == [start + 1, start - 1] and route.pass_radius.tolist() == [0.0, 0.0]
    assert plan_route(path, clearance).cells.tolist() == [start - 1]  # shortening drops the detour
