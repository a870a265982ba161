"""Actions of every numpy integer and float dtype mean their value, in the single, vector and MuJoCo envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from hrgl_bench.envs.actions import check_discrete_action, check_discrete_actions
from hrgl_bench.envs.config import Action, TaskConfig
from hrgl_bench.envs.grid.env import GridCoverageEnv, GridCoverageVectorEnv
from hrgl_bench.envs.registration import grid_env_id

INT_DTYPES = [np.dtype(c) for c in np.typecodes["AllInteger"]]
FLOAT_DTYPES = [np.dtype(c) for c in np.typecodes["Float"]]
ALL_DTYPES = INT_DTYPES + FLOAT_DTYPES
TASK = TaskConfig(map="urban", battery_range=(50, 100))


def test_every_dtype_is_covered():
    # int8..int64, uint8..uint64 (with the platform's long/longlong aliases), float16..longdouble.
    assert {d.name for d in INT_DTYPES} >= {"int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64"}
    assert {d.name for d in FLOAT_DTYPES} >= {"float16", "float32", "float64"}


@pytest.mark.parametrize("dtype", ALL_DTYPES, ids=str)
def test_single_env_takes_the_value_of_every_dtype(dtype):
    for action in Action:
        reference, typed = GridCoverageEnv(TASK), GridCoverageEnv(TASK)
        reference.reset(seed=3)
        typed.reset(seed=3)
        # A landing cell away from (0, 0): the overflow bug sent np.uint8(5) here to cell 0.
        for env in (reference, typed):
            env.core.pos[0] = env.core.landing_cells[-1]
        expected = reference.step(int(action))
        got = typed.step(dtype.type(int(action)))
        assert typed.core.cell_of(0) == reference.core.cell_of(0)
        assert got[1:4] == expected[1:4]
        for key in expected[0]:
            np.testing.assert_array_equal(got[0][key], expected[0][key])
        if action == Action.LAND:
            assert got[2] and got[4]["landed"], f"{dtype}(5) did not land"


@pytest.mark.parametrize("dtype", ALL_DTYPES, ids=str)
def test_vector_env_takes_the_value_of_every_dtype(dtype):
    actions = np.array([0, 1, 2, 3, 4, 5, 4, 1], dtype=dtype)
    reference, typed = GridCoverageVectorEnv(8, TASK), GridCoverageVectorEnv(8, TASK)
    reference.reset(seed=1)
    typed.reset(seed=1)
    for _ in range(3):
        expected = reference.step(actions.astype(np.int64))
        got = typed.step(actions)
        np.testing.assert_array_equal(typed.core.pos, reference.core.pos)
        np.testing.assert_array_equal(got[1], expected[1])
        np.testing.assert_array_equal(got[2], expected[2])


def _refused(call, *args):
    with pytest.raises(ValueError) as caught:
        call(*args)
    assert "\n" not in str(caught.value)
    return str(caught.value)


def test_values_that_are_not_actions_are_refused_for_every_dtype():
    for dtype in ALL_DTYPES:
        info = np.iinfo(dtype) if dtype.kind in "iu" else np.finfo(dtype)
        bad = [6, info.max] + ([-1, info.min] if dtype.kind != "u" else [])
        if dtype.kind == "f":
            bad += [2.5, np.nan, np.inf, -np.inf]
        for value in bad:
            scalar = dtype.type(value)
            assert "outside the action space Discrete(6)" in _refused(check_discrete_action, scalar, 6)
            batch = np.array([0, value], dtype=dtype)
            assert "outside the action space Discrete(6)" in _refused(check_discrete_actions, batch, 2, 6)
    for value in (True, np.bool_(False), "north", None, 1 + 0j, [1], np.array([1, 2])):
        _refused(check_discrete_action, value, 6)
    for value in (np.array([True, False]), np.array(["a", "b"]), np.array([1j, 2j]), [[0, 1]], 1, None):
        _refused(check_discrete_actions, value, 2, 6)


def test_vector_env_checks_the_shape_on_every_step_alike():
    vec = GridCoverageVectorEnv(4, TASK)
    vec.reset(seed=0)
    assert "got shape (3,)" in _refused(vec.step, np.zeros(3, dtype=np.int64))
    assert "got shape ()" in _refused(vec.step, 0)
    # Finish env 0's episode: its next step is an autoreset step, where the same checks hold.
    vec.core.pos[0] = vec.core.landing_cells[0]
    vec.step(np.array([5, 4, 4, 4]))
    assert vec._needs_reset[0]
    assert "got shape ()" in _refused(vec.step, 0)
    assert "got shape (3,)" in _refused(vec.step, np.zeros(3, dtype=np.int64))
    assert "action 7 is outside" in _refused(vec.step, np.array([7, 0, 0, 0]))
    vec.step(np.array([0, 4, 4, 4], dtype=np.uint8))
    assert not vec._needs_reset[0]


def test_cleanrl_pattern_stores_distinct_observations_by_default():
    """CleanRL's DQN loop: store ``(obs, next_obs.copy())``, then ``obs = next_obs``. ``dict.copy`` copies the
    dict but not its arrays, so with reused buffers every stored s equals s' (the bug this pins)."""
    vec = gym.make_vec(grid_env_id("urban"), num_envs=2)
    obs, _ = vec.reset(seed=0)
    core = vec.unwrapped.core
    h, w = core.map.shape
    cells = [core.pos.copy()]  # the truth, read off the core after every call
    stored = []
    for action in [1, 1, 2, 2, 1, 2, 1, 1, 2, 3]:
        next_obs, _, _, _, _ = vec.step(np.array([action, action]))
        cells.append(core.pos.copy())
        stored.append((obs, next_obs.copy()))
        obs = next_obs

    def position(cell):
        row, col = np.divmod(cell, w)
        return np.stack([row / (h - 1), col / (w - 1)], axis=1).astype(np.float32)

    moves = 0
    for i, (s, s2) in enumerate(stored):
        np.testing.assert_array_equal(s["position"], position(cells[i]))
        np.testing.assert_array_equal(s2["position"], position(cells[i + 1]))
        moves += int(not np.array_equal(cells[i], cells[i + 1]))
    assert moves >= 5  # the check above compared different s and s' on these steps


def test_copy_false_is_the_documented_fast_path():
    vec = gym.make_vec(grid_env_id("urban"), num_envs=2, copy=False)
    obs, _ = vec.reset(seed=0)
    before = obs["position"].copy()
    next_obs, *_ = vec.step(np.array([1, 1]))
    assert next_obs["position"] is obs["position"]  # the core's buffer, overwritten in place
    assert not np.array_equal(before, next_obs["position"])
    assert "copy must be True or False" in _refused(GridCoverageVectorEnv, 2, TASK, "no")


def test_quadrotor_env_takes_the_value_of_every_dtype():
    from hrgl_bench.envs.quadrotor.env import QuadrotorCoverageEnv

    env = QuadrotorCoverageEnv(TaskConfig(map="urban", battery_range=(50, 100), global_pool=3))
    try:
        core = env.task
        for dtype in ALL_DTYPES:
            for action in Action:
                assert core.check_action(dtype.type(int(action))) == int(action)
                assert core.check_action(np.array(int(action), dtype=dtype)) == int(action)
            _refused(core.check_action, dtype.type(6))
        env.reset(seed=0)
        _, _, terminated, _, info = env.step(np.uint8(Action.LAND))
        assert terminated and info["landed"], "np.uint8(5) must land the vehicle on its start pad"
    finally:
        env.close()
