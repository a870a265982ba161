"""Action masks (hrgl_bench.envs.masks): the refused and return-feasibility rules, derived by hand on small
maps, and their exposure in the batched core, the gym envs (``info["action_mask"]``, ``action_masks()``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hrgl_bench  # noqa: F401  (registers the ids)
from hrgl_bench.envs.config import Action, TaskConfig, task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.masks import ActionMasker, home_distances
from hrgl_bench.maps.graph import bfs_distances, map_graph
from hrgl_bench.maps.loader import parse_map_text

# One row: the pad at column 0, targets further east. home_dist(col) = col.
CORRIDOR = "L...TT\n"
N, E, S, W, HOVER, LAND = (int(a) for a in Action)


def corridor(rule: str = "return") -> ActionMasker:
    return ActionMasker.for_map(parse_map_text(CORRIDOR), tuple(Action), rule)


def test_home_distance_is_the_path_length_to_the_nearest_pad():
    gmap = parse_map_text("L.#.L\n..#..\n..T..\n")
    dist = home_distances(gmap).reshape(gmap.shape)
    # Row 2 column 2 is reached round the wall's foot: (0,0) -> (1,0)/(0,1) ... two moves from either pad.
    assert dist[0, 0] == 0 and dist[0, 4] == 0
    assert dist[2, 2] == 4 and dist[1, 1] == 2 and dist[2, 0] == 2
    assert bfs_distances(map_graph(gmap), 0).reshape(gmap.shape)[0, 3] == 7  # round the wall
    assert dist[0, 2] == np.iinfo(np.int32).max  # the wall cell itself is unreachable


def test_refused_rule_masks_what_the_safety_controller_would_refuse():
    mask = corridor("refused")(np.array([0, 2]), np.array([50, 50]))
    # On the pad (col 0): north, south, west leave the map; east, hover and land are fine.
    assert mask[0].tolist() == [False, True, False, False, True, True]
    # Off the pad (col 2): land is refused too.
    assert mask[1].tolist() == [False, True, False, True, True, False]


def test_return_rule_keeps_a_landing_reachable_with_the_budget_left():
    masker = corridor()
    # At column 2 a move east leaves b - 1 and needs home_dist(3) + 1 = 4: allowed from b = 5, not at b = 4.
    assert masker(np.array([2]), np.array([5]))[0, E]
    assert not masker(np.array([2]), np.array([4]))[0, E]
    # West needs home_dist(1) + 1 = 2, so b - 1 >= 2: allowed at b = 3, not at b = 2; hover needs b - 1 >= 3.
    at3 = masker(np.array([2]), np.array([3]))[0]
    assert at3[W] and not at3[HOVER] and not at3[E]
    # On the pad land is always allowed; with b = 1 it is the only action.
    assert masker(np.array([0]), np.array([1]))[0].tolist() == [False, False, False, False, False, True]


def test_return_rule_never_leaves_a_state_without_an_action():
    masker = corridor()
    # Column 4 with b = 2 cannot get home (needs 5): the row falls back to the one move closer to home, west, as
    # does the single env's path; a pad's row falls back to LAND.
    assert masker(np.array([4]), np.array([2]))[0].tolist() == [False, False, False, True, False, False]
    assert masker.mask_one(4, 2.0).tolist() == [False, False, False, True, False, False]
    # A wall-locked cell with no way home keeps its non-refused actions.
    boxed = ActionMasker.for_map(parse_map_text("L#.\n.#.\n", validate=False), tuple(Action), "return")
    assert boxed(np.array([2]), np.array([1]))[0].tolist() == [False, False, True, False, True, False]


def test_must_return_and_home_step():
    masker = corridor()
    # home_dist(3) = 3: a step out and back costs two more units, so at b = home + 2 = 5 the UAV must go home.
    assert masker.must_return(np.array([3, 3]), np.array([5, 6])).tolist() == [True, False]
    assert masker.home_step(np.array([3, 1, 0])).tolist() == [W, W, LAND]


def test_a_random_policy_inside_the_return_mask_always_lands():
    core = GridCore(task_config_for_map("urban", action_mask="return"), 16, seed=3)
    rng = np.random.default_rng(0)
    core.reset()
    episodes = landed = 0
    while episodes < 64:
        mask = core.action_masks()
        actions = np.argmax(rng.random(mask.shape) * mask, axis=1)
        result = core.step(actions)
        ended = np.flatnonzero(result.terminated | result.truncated)
        if len(ended):
            episodes += len(ended)
            landed += int(core.landed[ended].sum())
            core.reset(ended, observe=False)
    assert landed == episodes
    assert not core.crashed.any() and core.safety_activations.sum() == 0  # refused moves are masked too


def test_the_refused_rule_alone_lets_a_random_policy_crash():
    core = GridCore(task_config_for_map("urban", action_mask="refused"), 16, seed=3)
    rng = np.random.default_rng(0)
    core.reset()
    refused = crashed = 0
    for _ in range(200):
        mask = core.action_masks()
        actions = np.argmax(rng.random(mask.shape) * mask, axis=1)
        result = core.step(actions)
        refused += int(result.refused.sum())
        ended = np.flatnonzero(result.terminated | result.truncated)
        crashed += int(core.crashed[ended].sum())
        core.reset(ended, observe=False)
    assert refused == 0 and crashed > 0


def test_none_rule_allows_everything_and_bad_rules_are_named():
    assert corridor("none")(np.array([0]), np.array([1])).all()
    with pytest.raises(ValueError, match="action_mask"):
        TaskConfig(action_mask="always")


def test_gym_envs_expose_the_mask_in_info_and_action_masks():
    env = gym.make("hrgl_bench/GridCoverage-Urban-v0", action_mask="return")
    obs, info = env.reset(seed=0)
    core = env.unwrapped.core
    expected = core.masker(core.pos, core.budget())[0]
    np.testing.assert_array_equal(info["action_mask"], expected)
    np.testing.assert_array_equal(env.unwrapped.action_masks(), expected)
    assert info["action_mask"][LAND]  # every episode starts on a pad
    _, _, _, _, info = env.step(int(np.flatnonzero(info["action_mask"][:4])[0]))
    assert not info["action_mask"][LAND] or core.map.landing.reshape(-1)[core.pos[0]]
    vec = gym.make_vec("hrgl_bench/GridCoverage-Urban-v0", num_envs=3, action_mask="refused")
    _, info = vec.reset(seed=1)
    assert info["action_mask"].shape == (3, 6) and info["action_mask"][:, LAND].all()
    np.testing.assert_array_equal(vec.unwrapped.action_masks(), info["action_mask"])


def test_the_single_env_path_equals_the_batched_rule():
    gmap = parse_map_text("L.#.L\n..#..\n..T..\n")
    for rule in ("none", "refused", "return"):
        masker = ActionMasker.for_map(gmap, tuple(Action), rule)
        cells = np.flatnonzero(~gmap.blocked.reshape(-1))
        for budget in (1, 2, 3, 5, 9):
            batched = masker(cells, np.full(len(cells), budget))
            for row, cell in enumerate(cells):
                np.testing.assert_array_equal(masker.mask_one(int(cell), budget), batched[row])


def test_home_step_takes_the_closer_move_that_sees_most():
    masker = ActionMasker.for_map(parse_map_text("L..\n...\n..T\n"), tuple(Action), "return")
    centre = np.array([4])  # (1, 1): north (0, 1) and west (1, 0) are both one step closer to the pad
    assert masker.home_step(centre).tolist() == [N]  # no gains: the first in the action order
    gains = np.zeros((1, 6))
    gains[0, W], gains[0, E], gains[0, N] = 5.0, 9.0, 3.0  # east is not closer: never chosen
    assert masker.home_step(centre, gains).tolist() == [W]
