"""The planned low level (``HierarchyConfig.low_level = "planned"``): shortest paths on hand-made maps."""

from __future__ import annotations

import numpy as np
import pytest

from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.envs.config import Action, TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.masks import ActionMasker
from hrgl_bench.experiment.train import TrainConfig, train
from hrgl_bench.maps.loader import parse_map_text

# A wall with one gap at column 4: from the pad (0, 0) to (4, 0) the shortest path goes 4 columns east to the
# gap, 4 rows down through it... by hand: 1 down, 4 east, 2 down (through the gap), 4 west, 1 down = 12 moves.
WALL = """\
L.....
......
####.#
......
T.....
"""
WALL_TASK = TaskConfig(map="wall", battery_range=(40, 40), local_size=5, global_pool=1, action_mask="return")


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/agents/conftest.py


def wall_core() -> GridCore:
    return GridCore(WALL_TASK, 1, seed=0, gmap=parse_map_text(WALL))


def planned_agent(core: GridCore, horizon: int = 20, **params):
    config = method_config("hrl", {"low_level": "planned", "subgoal_horizon": horizon, **params}, seed=0)
    return build_agent("hrl", config, WALL_TASK, 0, core)


def test_planned_low_level_flies_the_hand_counted_shortest_path_through_the_gap():
    core = wall_core()
    agent = planned_agent(core)
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    width = core.map.shape[1]
    goal = 4 * width + 0
    ctx = agent.option_state(core)
    ctx.hl_action[0] = int(np.flatnonzero(agent.subgoals.cells == goal)[0])  # the test's subgoal, not the policy's
    ctx.subgoal[0], ctx.returning[0], ctx.needs_decision[0] = goal, False, False
    path = [int(core.pos[0])]
    for _ in range(30):
        actions = agent.act(obs, core, expire_options=False)
        core.step(actions)
        obs = core.observe()
        path.append(int(core.pos[0]))
        if path[-1] == goal:
            break
    assert path[-1] == goal
    assert len(path) - 1 == 12  # the hand-counted shortest path
    assert 2 * width + 4 in path  # through the gap
    assert not core.map.blocked.reshape(-1)[path].any()


def test_planned_low_level_trains_no_low_level_network_and_counts_its_steps():
    agent = planned_agent(wall_core(), horizon=6, high={"learning_starts": 8})
    train(agent, WALL_TASK, TrainConfig(total_env_steps=200, num_envs=2, eval_every=200, eval_episodes=1,
                                        eval_envs=1), gmap=parse_map_text(WALL))
    assert agent.low.updates == 0 and agent.low.replay.size == 0
    assert agent.high.updates > 0
    assert 0 < agent.env_steps <= 200


def test_descend_takes_the_allowed_move_that_lowers_the_field_and_sees_most():
    actions = tuple(Action)  # NORTH, EAST, SOUTH, WEST, HOVER, LAND
    masker = ActionMasker.for_map(parse_map_text(WALL), actions, "return")
    # From (0, 1) (EAST and SOUTH both open) toward (0, 4): only EAST lowers the BFS field (3 -> 2).
    here, after = np.array([3]), np.array([[4, 2, 4, 4, 3, 3]])
    pos = np.array([0 * 6 + 1])
    assert masker.descend(pos, here, after).tolist() == [1]
    # Two equally short moves (EAST and SOUTH toward a diagonal goal): the gains decide, then the order.
    after = np.array([[4, 2, 2, 4, 3, 3]])
    gains = np.array([[0.0, 1.0, 5.0, 0.0, 0.0, 0.0]])
    assert masker.descend(pos, here, after, gains).tolist() == [2]
    assert masker.descend(pos, here, after).tolist() == [1]
    # The mask removes SOUTH: EAST is left; with both masked there is no step (-1).
    allowed = np.array([[True, True, False, True, True, True]])
    assert masker.descend(pos, here, after, gains, allowed=allowed).tolist() == [1]
    allowed[0, 1] = False
    assert masker.descend(pos, here, after, gains, allowed=allowed).tolist() == [-1]


def fly_one_option(option_limit: str) -> tuple[int, bool]:
    """(steps, arrived) of one planned option toward (4, 0), 12 hand-counted moves away, with k = 6."""
    core = wall_core()
    agent = planned_agent(core, horizon=6, option_limit=option_limit)
    goal = 4 * core.map.shape[1]
    target = int(np.flatnonzero(agent.subgoals.cells == goal)[0])
    agent.high.act = lambda *args, **kwargs: np.array([target])  # the high level picks (4, 0)
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    ctx = agent.option_state(core)
    for step in range(1, 30):
        actions = agent.act(obs, core)
        result = core.step(actions)
        before, obs = obs, core.observe()
        agent.observe(before, actions, result, obs, core)
        if ctx.needs_decision[0]:
            return step, int(core.pos[0]) == goal
    raise AssertionError("the option never ended")


def test_option_limit_k_cuts_a_far_subgoal_and_reach_lets_it_arrive():
    assert fly_one_option("k") == (6, False)
    assert fly_one_option("reach") == (12, True)  # limit max(6, 2 * 12) = 24: it arrives in its 12 moves


def first_random_distances(reach: bool) -> list[int]:
    """BFS distances of the prefill's first random subgoal from the pad, over 8 envs and 5 agent seeds."""
    distances = []
    for seed in range(5):
        core = GridCore(WALL_TASK, 8, seed=seed, gmap=parse_map_text(WALL))
        config = method_config("hrl", {"subgoal_horizon": 3, "random_subgoal_steps": 100,
                                       "random_subgoal_reach": reach}, seed=seed)
        agent = build_agent("hrl", config, WALL_TASK, seed, core)
        obs = core.reset()
        agent.begin_episodes(core, np.arange(8))
        agent.act(obs, core, explore=True)
        distances += agent.option_state(core).decision_distance.tolist()
    return [d for d in distances if d >= 0]  # -1: return-and-land, which the prefill may also draw


def test_random_subgoal_reach_draws_the_prefill_within_k_and_uniform_does_not():
    near = first_random_distances(True)
    assert max(near) <= 3 and min(near) >= 1  # from (0, 0): (0,1)..(0,3), (1,0)..(1,2), ... all <= 3 moves
    assert len(set(near)) == 3  # the draw is spread over the cells at 1, 2 and 3 moves
    assert max(first_random_distances(False)) > 3  # the uniform draw reaches beyond k (so this test can fail)
