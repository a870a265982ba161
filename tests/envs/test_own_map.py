"""Envs on a map of one's own: ``hrgl_bench/GridCoverage-v0`` takes the map's preset from its size, and every env's
``info["start_cell"]`` is the (row, col) that ``start_cell=`` takes."""

from __future__ import annotations

import gymnasium as gym
import pytest

import hrgl_bench  # noqa: F401  (registers the ids)
from hrgl_bench.envs.registration import OWN_MAP_ID
from hrgl_bench.maps.shipped import MAP_PRESETS, MAP_SHAPES, preset_for_size

CITY = "generated:32x32:seed=4"


def test_a_shipped_maps_size_gives_its_own_preset():
    for name, shape in MAP_SHAPES.items():
        size = preset_for_size(shape)
        assert (size.global_pool, size.battery_range, size.like) == (
            MAP_PRESETS[name]["global_pool"], tuple(MAP_PRESETS[name]["battery_range"]), name)


def test_other_sizes_follow_the_nearest_shipped_map_with_the_battery_scaled_by_the_sides():
    # 32x32: nearest by ratio of cells is Industrial (24x24, 1024/576 = 1.8 against 2500/1024 = 2.4).
    size = preset_for_size((32, 32))
    assert (size.like, size.global_pool, size.battery_range) == ("industrial", 4, (round(80 * 32 / 24),
                                                                               round(140 * 32 / 24)))
    assert preset_for_size((40, 40)).like == "mahan"
    assert preset_for_size((3, 3)).global_pool == 3 and preset_for_size((2, 2)).global_pool == 2  # <= the side


def test_the_own_map_id_takes_the_preset_from_the_maps_size_and_keyword_overrides_win():
    env = gym.make(OWN_MAP_ID, map=CITY)
    config = env.unwrapped.config
    assert (config.global_pool, config.battery_range, config.max_steps) == (4, (107, 187), 187)
    assert env.spec.max_episode_steps is None  # no TimeLimit at the wrong length: the task's max_steps ends episodes
    chosen = gym.make(OWN_MAP_ID, map=CITY, battery_range=(30, 40), global_pool=2).unwrapped.config
    assert (chosen.global_pool, chosen.battery_range, chosen.max_steps) == (2, (30, 40), 40)
    mahan = gym.make(OWN_MAP_ID, map="mahan").unwrapped.config
    assert (mahan.global_pool, mahan.battery_range) == (5, (250, 350))  # a shipped map keeps its own preset
    with pytest.raises(TypeError, match=r"GridCoverage-v0 needs map=\.\.\."):
        gym.make(OWN_MAP_ID)
    vec = gym.make_vec(OWN_MAP_ID, num_envs=3, map=CITY)
    assert vec.config.battery_range == (107, 187)
    vec.close()


def test_a_map_path_on_a_shipped_maps_id_says_which_preset_it_keeps():
    with pytest.warns(UserWarning, match=r"GridCoverage-Urban-v0 with map='generated:32x32:seed=4': the task keeps "
                                         r"urban's preset .*GridCoverage-v0"):
        gym.make("hrgl_bench/GridCoverage-Urban-v0", map=CITY)


def test_start_cell_in_info_is_row_col_as_start_cell_takes_it():
    env = gym.make("hrgl_bench/GridCoverage-Urban-v0", start_cell=(2, 4))
    _, info = env.reset(seed=0)
    assert info["start_cell"] == (2, 4) and (info["start_row"], info["start_col"]) == (2, 4)
    _, _, _, _, info = env.step(4)
    assert info["start_cell"] == (2, 4)
    vec = gym.make_vec("hrgl_bench/GridCoverage-Urban-v0", num_envs=2, start_cell=(2, 4))
    _, info = vec.reset(seed=0)
    # As gymnasium's SyncVectorEnv batches the single envs' tuples: an object array of (row, col).
    assert info["start_cell"].dtype == object and info["start_cell"].tolist() == [(2, 4), (2, 4)]


def test_the_quadrotor_has_an_own_map_id_with_the_same_preset_and_no_step_cap():
    from hrgl_bench.envs.quadrotor.registration import OWN_MAP_ID as QUADROTOR_OWN_MAP_ID

    env = gym.make(QUADROTOR_OWN_MAP_ID, map=CITY)
    config = env.unwrapped.config
    assert (config.global_pool, config.battery_range, config.max_steps) == (4, (107, 187), None)
    obs, info = env.reset(seed=0)
    assert "vehicle" in obs and len(info["start_cell"]) == 2
    env.close()
    with pytest.raises(TypeError, match=r"QuadrotorCoverage-v0 needs map=\.\.\."):
        gym.make(QUADROTOR_OWN_MAP_ID)
