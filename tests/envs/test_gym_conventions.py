"""gymnasium 1.x's conventions on the grid envs: list seeds on vector reset, a real ``max_episode_steps``, the
same-step autoreset mode against gymnasium's own ``SyncVectorEnv``, direct constructors that take the map's
preset, and making an id without importing hrgl_bench first."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import hrgl_bench  # noqa: F401  (registers the environments)
from hrgl_bench.envs.config import TaskConfig, TaskConfigError, task_config_for_map
from hrgl_bench.envs.grid.env import GridCoverageEnv, GridCoverageVectorEnv
from hrgl_bench.envs.registration import grid_env_id
from hrgl_bench.maps.shipped import MAP_PRESETS, SHIPPED_MAPS

# Short batteries, so that a few hundred steps end many episodes (by landing, crash and truncation).
SHORT = task_config_for_map("urban", battery_range=(5, 12), max_steps=9)


def _same_obs(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


# --- seeds --------------------------------------------------------------------------------------------------

def test_vector_reset_takes_one_seed_per_env():
    vec = GridCoverageVectorEnv(4, SHORT)
    obs, _ = vec.reset(seed=[7, 3, 11, 0])
    for i, seed in enumerate((7, 3, 11, 0)):
        single, _ = GridCoverageEnv(SHORT).reset(seed=seed)
        assert _same_obs({k: v[i] for k, v in obs.items()}, single)
    # An int is the list [seed, seed + 1, ...], as in gymnasium's vector envs.
    listed, _ = vec.reset(seed=[5, 6, 7, 8])
    counted, _ = vec.reset(seed=5)
    assert _same_obs(listed, counted)


def test_a_none_seed_keeps_that_envs_generator():
    vec, reference = GridCoverageVectorEnv(3, SHORT), GridCoverageVectorEnv(3, SHORT)
    vec.reset(seed=0)
    reference.reset(seed=0)
    obs, _ = vec.reset(seed=[None, 40, None])
    expected, _ = reference.reset()  # no reseeding: each env's next episode from its own generator
    fresh, _ = GridCoverageEnv(SHORT).reset(seed=40)
    for i in (0, 2):
        assert _same_obs({k: v[i] for k, v in obs.items()}, {k: v[i] for k, v in expected.items()})
    assert _same_obs({k: v[1] for k, v in obs.items()}, fresh)


@pytest.mark.parametrize("seed,error,words", [
    ([0, 1, 2], ValueError, "expected 4, got 3"),
    ([0, 1, -2, 3], ValueError, "seed[2] must be an int >= 0 or None, got -2"),
    ([0, 1.5, 2, 3], ValueError, "seed[1] must be an int >= 0 or None, got 1.5"),
    ("0123", TypeError, "got '0123' (str)"),
    (1.5, TypeError, "got 1.5 (float)"),
])
def test_bad_seeds_are_refused_by_value(seed, error, words):
    with pytest.raises(error) as caught:
        GridCoverageVectorEnv(4, SHORT).reset(seed=seed)
    assert words in str(caught.value)


# --- the episode limit ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", SHIPPED_MAPS)
def test_every_grid_id_states_its_episode_limit(name):
    longest = MAP_PRESETS[name]["battery_range"][1]
    assert gym.spec(grid_env_id(name)).max_episode_steps == longest
    env = gym.make(grid_env_id(name))
    assert env.spec.max_episode_steps == longest and env.unwrapped.config.max_steps == longest
    assert gym.make_vec(grid_env_id(name), num_envs=2).config.max_steps == longest


def test_the_limit_ends_no_episode_before_its_battery():
    """Every action costs a unit, so the longest battery's episode ends by the battery on the limit's step."""
    env = gym.make(grid_env_id("urban"), battery_range=(100, 100))
    env.reset(seed=0)
    hover = env.unwrapped.config.actions.index(4)
    steps = 0
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(hover)
        steps += 1
    assert steps == 100 and terminated and info["crashed"]


def test_make_vec_truncates_at_max_episode_steps_like_gym_makes_time_limit():
    vec = gym.make_vec(grid_env_id("urban"), num_envs=2, max_episode_steps=3)
    assert vec.config.max_steps == 3
    with pytest.warns(UserWarning, match="max_episode_steps=100 truncates them sooner"):
        cut = gym.make_vec(grid_env_id("urban"), num_envs=2, battery_range=(200, 300))
    assert cut.config.max_steps == 100
    whole = gym.make_vec(grid_env_id("urban"), num_envs=2, battery_range=(200, 300), max_episode_steps=300)
    assert whole.config.max_steps == 300


# --- same-step autoreset ----------------------------------------------------------------------------------

def test_same_step_autoreset_matches_gymnasiums_sync_vector_env():
    n = 6
    ours = GridCoverageVectorEnv(n, SHORT, autoreset_mode=AutoresetMode.SAME_STEP)
    theirs = SyncVectorEnv([lambda: GridCoverageEnv(SHORT) for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
    assert ours.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    obs, _ = ours.reset(seed=3)
    expected, _ = theirs.reset(seed=3)
    assert _same_obs(obs, expected)
    rng = np.random.default_rng(0)
    endings = 0
    for _ in range(300):
        actions = rng.integers(0, ours.single_action_space.n, size=n)
        obs, reward, terminated, truncated, info = ours.step(actions)
        e_obs, e_reward, e_terminated, e_truncated, e_info = theirs.step(actions)
        assert _same_obs(obs, e_obs)
        assert np.allclose(reward, e_reward) and np.array_equal(terminated, e_terminated)
        assert np.array_equal(truncated, e_truncated)
        assert ("final_obs" in info) == ("final_obs" in e_info)
        if "final_obs" in info:
            endings += int(info["_final_obs"].sum())
            assert np.array_equal(info["_final_obs"], e_info["_final_obs"])
            assert np.array_equal(info["_final_info"], e_info["_final_info"])
            for i in np.flatnonzero(info["_final_obs"]):
                assert _same_obs(info["final_obs"][i], e_info["final_obs"][i])
            for key, value in e_info["final_info"].items():
                # The return sums its terms in another order in the single env's scalar path.
                same = np.allclose if key == "return" else np.array_equal
                assert same(info["final_info"][key], value), key
        for key in ("coverage", "steps", "battery", "action_mask"):
            assert np.array_equal(info[key], e_info[key]), key
    assert endings > 50


def test_same_step_autoreset_by_name_through_make_vec():
    vec = gym.make_vec(grid_env_id("urban"), num_envs=2, autoreset_mode="SameStep")
    assert vec.autoreset_mode is AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="autoreset_mode must be one of NextStep, SameStep .* got 'Disabled'"):
        GridCoverageVectorEnv(2, SHORT, autoreset_mode="Disabled")


# --- constructors take the map's preset ------------------------------------------------------------------

@pytest.mark.parametrize("name", SHIPPED_MAPS)
def test_grid_constructors_take_the_maps_preset_like_the_ids(name):
    registered = gym.make(grid_env_id(name)).unwrapped.config
    assert GridCoverageEnv(map=name).config == registered
    assert GridCoverageVectorEnv(2, map=name).config == registered
    assert registered.battery_range == MAP_PRESETS[name]["battery_range"]
    assert registered.global_pool == MAP_PRESETS[name]["global_pool"]


def test_a_config_given_is_kept_and_a_bad_map_is_named():
    assert GridCoverageEnv(TaskConfig(map="mahan")).config.battery_range == TaskConfig().battery_range
    assert GridCoverageEnv(map="mahan", battery_range=(10, 20)).config.battery_range == (10, 20)
    with pytest.raises(TaskConfigError, match=r"^map must be a map name.*got 5 \(int\)"):
        GridCoverageEnv(map=5)


def test_the_quadrotor_dm_env_takes_the_maps_preset():
    from hrgl_bench.envs.quadrotor.dm_env_adapter import QuadrotorCoverageDmEnv
    from hrgl_bench.envs.quadrotor.registration import quadrotor_env_id

    config = QuadrotorCoverageDmEnv(map="urban").task.config
    assert config.battery_range == MAP_PRESETS["urban"]["battery_range"]
    assert config == gym.make(quadrotor_env_id("urban")).unwrapped.config


# --- making an id without importing hrgl_bench -----------------------------------------------------------

def test_an_id_is_made_in_a_fresh_interpreter_with_the_module_prefix():
    """gymnasium 1.x loads no ``gymnasium.envs`` entry points (its plugin system went in 1.0), so the way to make
    an id without ``import hrgl_bench`` is gymnasium's ``"module:id"`` form, which imports the module first."""
    script = ("import sys, gymnasium as gym\n"
              f"env = gym.make('hrgl_bench:{grid_env_id('urban')}')\n"
              f"vec = gym.make_vec('hrgl_bench:{grid_env_id('urban')}', num_envs=2)\n"
              "print(type(env.unwrapped).__name__, type(vec).__name__)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["GridCoverageEnv", "GridCoverageVectorEnv"]
