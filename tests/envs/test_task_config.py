"""TaskConfig refuses wrong types and out-of-range values, naming the field; map-dependent bounds use the map."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from hrgl_bench.envs.config import RewardConfig, TaskConfig, TaskConfigError
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.registration import grid_env_id
from hrgl_bench.maps import visibility
from hrgl_bench.maps.gridmap import MapError

BAD = [
    # (overrides, field named first in the message, words in it)
    ({"random_targets": "no"}, "random_targets", "must be True or False, got 'no' (str)"),
    ({"allow_hover": "no"}, "allow_hover", "must be True or False"),
    ({"allow_hover": 1}, "allow_hover", "must be True or False"),
    ({"max_steps": 2.5}, "max_steps", "must be an integer >= 1, got 2.5 (float)"),
    ({"max_steps": 0}, "max_steps", "must be >= 1, got 0"),
    ({"max_steps": True}, "max_steps", "must be an integer"),
    ({"battery_range": (50.0, 90.0)}, "battery_range[0]", "must be an integer"),
    ({"battery_range": (50, 90.5)}, "battery_range[1]", "must be an integer"),
    ({"battery_range": (50,)}, "battery_range", "must hold 2 values"),
    ({"battery_range": "50-90"}, "battery_range", "must be a tuple"),
    ({"battery_range": (90, 50)}, "battery_range", "1 <= low <= high"),
    ({"battery_range": (1, 10**9)}, "battery_range", "<= 1000000"),
    ({"sensor_half_size": 2.5}, "sensor_half_size", "must be an integer >= 0, got 2.5"),
    ({"sensor_half_size": -1}, "sensor_half_size", "must be >= 0"),
    ({"local_size": 4}, "local_size", "must be a positive odd number, got 4"),
    ({"local_size": 17.0}, "local_size", "must be an integer"),
    ({"local_size": 1001}, "local_size", "<= 255"),
    ({"global_pool": 0}, "global_pool", "must be >= 1"),
    ({"global_pool": "3"}, "global_pool", "must be an integer"),
    ({"target_fraction": (0.5, 0.2)}, "target_fraction", "0 < low <= high <= 1"),
    ({"target_fraction": ("a", 0.2)}, "target_fraction[0]", "must be a finite number"),
    ({"target_fraction": (float("nan"), 0.2)}, "target_fraction[0]", "must be a finite number"),
    ({"milestones": ()}, "milestones", "one or more rates"),
    ({"milestones": (0.5, 1.5)}, "milestones", "in (0, 1]"),
    ({"milestones": 0.5}, "milestones", "must be a tuple"),
    ({"reward": {"crash": "big"}}, "reward.crash", "must be a finite number"),
    ({"reward": {"crahs": -10}}, "reward.crahs", "is not a reward constant"),
    ({"reward": "uavsim"}, "reward", "must be a RewardConfig or a dict"),
    ({"map": 3}, "map", "must be a map name"),
    ({"map": ""}, "map", "must be a map name"),
]


@pytest.mark.parametrize(("overrides", "name", "words"), BAD, ids=[f"{b[1]}={b[0]}" for b in BAD])
def test_bad_fields_are_refused_by_name(overrides, name, words):
    with pytest.raises(TaskConfigError) as caught:
        TaskConfig(**overrides)
    assert caught.value.field == name
    assert str(caught.value).startswith(f"{name} ") and words in str(caught.value)
    assert "\n" not in str(caught.value)


def test_good_values_are_normalised():
    task = TaskConfig(battery_range=[np.int64(50), 90], milestones=[0.5], target_fraction=(1, 1),
                      max_steps=np.int32(40), allow_hover=np.bool_(False), reward={"crash": -100})
    assert task.battery_range == (50, 90) and type(task.battery_range[0]) is int
    assert task.milestones == (0.5,) and task.target_fraction == (1.0, 1.0) and type(task.max_steps) is int
    assert task.allow_hover is False and task.reward == RewardConfig(crash=-100.0)
    assert hash(task) == hash(TaskConfig(battery_range=(50, 90), milestones=(0.5,), target_fraction=(1.0, 1.0),
                                         max_steps=40, allow_hover=False, reward=RewardConfig(crash=-100.0)))


def test_map_dependent_bounds_are_checked_before_any_table_is_built(monkeypatch):
    # A footprint of 201x201 cells would make visibility tables of millions of entries: the check comes first.
    def refuse(*args, **kwargs):
        raise AssertionError("a visibility table was built before the bounds were checked")

    monkeypatch.setattr(visibility, "visibility_table", refuse)
    with pytest.raises(MapError, match=r"sensor_half_size 100 is larger than a 18x18 map can use: at most 17"):
        GridCore(TaskConfig(map="urban", sensor_half_size=100), 1)
    with pytest.raises(MapError, match=r"global_pool 19 is larger than a 18x18 map can use: at most 18"):
        GridCore(TaskConfig(map="urban", global_pool=19), 1)
    monkeypatch.undo()
    GridCore(TaskConfig(map="urban", sensor_half_size=17, global_pool=18), 1)  # the largest that mean something


def test_registered_ids_refuse_another_map_and_bad_types():
    with pytest.raises(TaskConfigError, match="'mahan' conflicts with this id's map 'urban'"):
        gym.make(grid_env_id("urban"), map="mahan")
    with pytest.raises(TaskConfigError, match="'mahan' conflicts"):
        gym.make_vec(grid_env_id("urban"), num_envs=2, map="mahan")
    assert gym.make(grid_env_id("urban"), map="urban").unwrapped.config.map == "urban"
    with pytest.raises(TaskConfigError, match="random_targets must be True or False"):
        gym.make(grid_env_id("urban"), random_targets="no")
    with pytest.raises(TypeError, match=r"unknown task parameter\(s\) \['copy'\]"):
        gym.make(grid_env_id("urban"), copy=True)
