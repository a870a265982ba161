"""The grid coverage task's rules, observation, interfaces and bad-input errors, on small hand-made maps."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hrgl_bench  # noqa: F401  (registers the environments)
from hrgl_bench.envs.config import Action, RewardConfig, TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.grid.env import GridCoverageEnv, GridCoverageVectorEnv
from hrgl_bench.envs.registration import grid_env_id
from hrgl_bench.maps.gridmap import MapError
from hrgl_bench.maps.loader import parse_map_text
from hrgl_bench.maps.shipped import SHIPPED_MAPS
from hrgl_bench.maps.visibility import visible_mask

N, E, S, W, HOVER, LAND = (int(a) for a in Action)

# 7 x 7: landing at the top-left, a wall in column 3 rows 1-5, targets behind it, an NFZ at (6, 0).
WALL_MAP = """\
L......
...#TT.
...#TT.
.T.#TT.
...#...
...#...
N......
"""


def make_core(text: str = WALL_MAP, num_envs: int = 1, seed: int = 0, **overrides) -> GridCore:
    params = {"battery_range": (30, 30), "local_size": 5, "global_pool": 3, **overrides}
    core = GridCore(TaskConfig(map="test", **params), num_envs, seed=seed, gmap=parse_map_text(text))
    core.reset()
    return core


def cell(core: GridCore, env: int = 0) -> tuple[int, int]:
    return core.cell_of(env)


def act(core: GridCore, action: int):
    return core.step(np.array([action] * core.num_envs))


# --- movement, blocking and the safety controller --------------------------------------------------------

def test_moves_follow_compass_with_north_up():
    core = make_core()
    assert cell(core) == (0, 0)
    act(core, E)
    assert cell(core) == (0, 1)
    act(core, S)
    assert cell(core) == (1, 1)
    act(core, W)
    assert cell(core) == (1, 0)
    act(core, N)
    assert cell(core) == (0, 0)


@pytest.mark.parametrize("path,blocked_move", [
    ([], N),                  # off the top edge
    ([], W),                  # off the left edge
    ([E, E, S], E),           # into the wall at (1, 3)
    ([S] * 5, S),             # into the NFZ at (6, 0)
])
def test_blocked_moves_stay_put_and_count_as_safety_activations(path, blocked_move):
    core = make_core()
    for a in path:
        act(core, a)
    before = cell(core)
    result = act(core, blocked_move)
    assert cell(core) == before
    assert result.refused[0]
    assert core.safety_activations[0] == 1
    assert result.reward[0] == pytest.approx(RewardConfig().step + RewardConfig().blocked)


def test_hover_stays_without_penalty_and_can_be_removed():
    core = make_core()
    result = act(core, HOVER)
    assert cell(core) == (0, 0) and not result.refused[0]
    no_hover = make_core(allow_hover=False)
    assert no_hover.num_actions == 5 and no_hover.actions[4] == Action.LAND
    result = act(no_hover, 4)
    assert result.terminated[0] and no_hover.landed[0]


# --- battery and landing -----------------------------------------------------------------------------------

def test_every_action_costs_one_battery_unit_and_empty_battery_crashes():
    core = make_core(battery_range=(3, 3))
    assert core.battery[0] == 3
    act(core, E)
    act(core, HOVER)
    assert core.battery[0] == 1
    result = act(core, E)
    assert result.terminated[0] and core.crashed[0] and not core.landed[0]
    assert result.reward[0] == pytest.approx(RewardConfig().step + RewardConfig().crash)


def test_battery_is_drawn_per_episode_from_the_range():
    core = make_core(battery_range=(10, 20), num_envs=64)
    assert core.battery.min() >= 10 and core.battery.max() <= 20 and len(set(core.battery.tolist())) > 3


def test_landing_succeeds_only_on_a_landing_zone():
    core = make_core()
    act(core, E)
    result = act(core, LAND)
    assert not result.terminated[0] and result.refused[0]
    assert result.reward[0] == pytest.approx(RewardConfig().step + RewardConfig().blocked)
    act(core, W)
    result = act(core, LAND)
    assert result.terminated[0] and core.landed[0] and not core.crashed[0]
    assert result.reward[0] == 0.0
    assert core.metrics()["cral"][0] == pytest.approx(core.coverage.coverage_rate[0])


def test_landing_with_the_last_battery_unit_is_not_a_crash():
    core = make_core(battery_range=(1, 1))
    result = act(core, LAND)
    assert result.terminated[0] and core.landed[0] and not core.crashed[0]


def test_max_steps_truncates():
    core = make_core(max_steps=2)
    assert not act(core, E).truncated[0]
    result = act(core, E)
    assert result.truncated[0] and not result.terminated[0]


# --- the sensor -------------------------------------------------------------------------------------------

def test_line_of_sight_is_blocked_behind_a_wall():
    gmap = parse_map_text(WALL_MAP)
    seen = visible_mask(gmap, 2, 2, half_size=2)
    assert not seen[2, 4] and not seen[1, 4] and not seen[3, 4]  # shadowed by the wall column
    assert not seen[2, 3]  # obstacle cells are never reported as seen
    assert seen[0, 0] and seen[4, 0] and seen[2, 2]


def test_targets_behind_the_wall_are_seen_from_the_other_side():
    gmap = parse_map_text(WALL_MAP)
    assert visible_mask(gmap, 2, 6)[2, 4]


def test_footprint_is_clipped_at_the_border():
    gmap = parse_map_text(WALL_MAP)
    seen = visible_mask(gmap, 0, 0, half_size=2)
    assert seen.sum() == 9  # the 3 x 3 quarter of the 5 x 5 footprint that lies on the map
    assert seen[:3, :3].all()


def test_start_view_does_not_count_and_coverage_accumulates():
    core = make_core()
    assert core.coverage.covered[0] == 0  # nothing is seen before the first action
    act(core, S)  # at (1, 0): sees the target at (3, 1)
    act(core, S)
    assert core.coverage.covered[0] == 1
    assert core.coverage.coverage_rate[0] == pytest.approx(1 / 7)


def test_each_newly_covered_cell_pays_the_coverage_reward_once():
    core = make_core()
    result = act(core, S)  # at (1, 0): the target at (3, 1) enters the footprint
    assert result.newly_covered[0] == 1
    assert result.reward[0] == pytest.approx(RewardConfig().step + RewardConfig().coverage)
    result = act(core, HOVER)
    assert result.newly_covered[0] == 0 and result.reward[0] == pytest.approx(RewardConfig().step)


def test_milestone_step_is_the_first_step_reaching_it():
    core = make_core(milestones=(0.05, 0.99))
    act(core, E)
    act(core, S)
    metrics = core.metrics()
    assert metrics["steps_to_0.05"][0] == 2 and metrics["steps_to_0.99"][0] == -1


# --- observations -----------------------------------------------------------------------------------------

def test_local_padding_values_at_exactly_the_edges():
    core = make_core(local_size=5)
    obs = core.observe()
    local = obs["local"][0]  # UAV at (0, 0): rows/cols 0-1 of the crop lie off the map
    obstacle, nfz, landing, target = local
    assert (obstacle[:2, :] == 1).all() and (obstacle[:, :2] == 1).all()
    assert (nfz[:2, :] == 1).all() and (nfz[:, :2] == 1).all()
    assert (landing[:2, :] == 0).all() and (target[:2, :] == 0).all()
    assert landing[2, 2] == 1  # the UAV's own cell, the crop centre
    assert obstacle[2, 2] == 0 and obstacle[3, 4] == 0 and obstacle[2:, 2:].sum() == 0


def test_local_crop_shows_the_wall_and_targets_egocentrically():
    core = make_core(local_size=5)
    for a in (S, S, E, E):
        act(core, a)
    local = core.observe()["local"][0]
    assert (local[0, :, 3] == [0, 1, 1, 1, 1]).all()  # the wall (rows 1-5) one column east of the UAV
    assert local[3, 1, 4] == 1 and local[3, 2, 4] == 1


def test_global_maps_are_average_pooled_with_padding():
    core = make_core(global_pool=3)
    glob = core.observe()["global"][0]
    assert glob.shape == (5, 3, 3)
    assert glob[0, 0, 1] == pytest.approx(2 / 9)  # block rows 0-2, cols 3-5 holds two wall cells
    # The bottom-right block covers row 6, col 6 only; the other 8 cells are padding (obstacle = 1).
    assert glob[0, 2, 2] == pytest.approx(8 / 9)
    assert glob[3, 0, 1] == pytest.approx(4 / 9)  # targets at (1-2, 4-5)
    assert glob[4].sum() == 1.0 and glob[4, 0, 0] == 1.0
    assert core.observe()["battery"][0, 0] == pytest.approx(1.0)


def test_global_target_channel_tracks_coverage():
    core = make_core(global_pool=3)
    before = core.observe()["global"][0, 3].copy()
    act(core, S)
    after = core.observe()["global"][0, 3]
    assert after[1, 0] == pytest.approx(before[1, 0] - 1 / 9)


def test_position_and_battery_are_normalised():
    core = make_core()
    act(core, E)
    obs = core.observe()
    assert obs["position"][0] == pytest.approx([0.0, 1 / 6])
    assert obs["battery"][0, 0] == pytest.approx(29 / 30)


# --- determinism and batching -----------------------------------------------------------------------------

def test_determinism_under_a_seed():
    def rollout(seed):
        env = GridCoverageEnv(TaskConfig(map="urban"))
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        trace = [obs["position"].tolist(), env.core.battery.tolist()]
        for _ in range(60):
            obs, reward, terminated, truncated, info = env.step(int(rng.integers(0, 6)))
            trace.append((obs["position"].tolist(), reward, info["coverage"]))
            if terminated or truncated:
                obs, _ = env.reset()
        return trace

    assert rollout(3) == rollout(3)
    assert rollout(3) != rollout(4)


@pytest.mark.parametrize("random_targets", [False, True])
def test_batched_core_equals_n_single_environments(random_targets):
    n, seed = 6, 11
    config = TaskConfig(map="urban", battery_range=(20, 40), random_targets=random_targets)
    vec = GridCoverageVectorEnv(n, config)
    singles = [GridCoverageEnv(config) for _ in range(n)]
    vobs, _ = vec.reset(seed=seed)
    sobs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    rng = np.random.default_rng(0)
    pending = [False] * n
    for _ in range(120):
        for i in range(n):
            for key in vobs:
                np.testing.assert_array_equal(vobs[key][i], sobs[i][key], err_msg=f"env {i} key {key}")
        actions = rng.integers(0, 6, size=n)
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(actions)
        for i, env in enumerate(singles):
            if pending[i]:
                sobs[i], _ = env.reset()
                pending[i] = False
                assert vrew[i] == 0.0
                continue
            sobs[i], reward, terminated, truncated, info = env.step(int(actions[i]))
            assert vrew[i] == pytest.approx(reward)
            assert vterm[i] == terminated and vtrunc[i] == truncated
            assert vinfo["coverage"][i] == pytest.approx(info["coverage"])
            pending[i] = terminated or truncated


# --- gymnasium interfaces ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", SHIPPED_MAPS)
def test_check_env_passes_on_every_registered_id(name):
    env = gym.make(grid_env_id(name), render_mode="rgb_array")
    check_env(env.unwrapped)
    frame = env.unwrapped.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0


def test_make_vec_uses_the_batched_core():
    vec = gym.make_vec(grid_env_id("urban"), num_envs=4)
    obs, _ = vec.reset(seed=0)
    assert isinstance(vec, GridCoverageVectorEnv) and obs["local"].shape == (4, 4, 17, 17)
    obs, reward, *_ = vec.step(vec.action_space.sample())
    assert reward.shape == (4,)


def test_render_draws_trajectory_and_coverage():
    env = GridCoverageEnv(TaskConfig(map="urban"), render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for a in (S, S, E, E, S):
        env.step(a)
    assert first.shape == env.render().shape and not np.array_equal(first, env.render())


# --- bad input --------------------------------------------------------------------------------------------

def test_action_outside_the_action_space_is_rejected():
    env = GridCoverageEnv(TaskConfig(map="urban"))
    env.reset(seed=0)
    for bad in (6, -1, 2.5, "north", None):
        with pytest.raises(ValueError, match="outside the action space"):
            env.step(bad)


def test_batch_of_wrong_shape_or_dtype_is_rejected():
    core = make_core(num_envs=3)
    with pytest.raises(ValueError, match=r"batch of 3 actions with shape \(3,\), got shape \(2,\)"):
        core.step(np.zeros(2, dtype=np.int64))
    with pytest.raises(ValueError, match="actions must be integers, got dtype complex128"):
        core.step(np.zeros(3, dtype=complex))
    with pytest.raises(ValueError, match="action 0.5 is outside the action space Discrete"):
        core.step(np.array([0.0, 0.5, 1.0]))
    with pytest.raises(ValueError, match="action 9 is outside"):
        core.step(np.array([0, 9, 0]))


def test_step_after_the_episode_ended_requires_reset():
    env = GridCoverageEnv(TaskConfig(map="urban"))
    env.reset(seed=0)
    env.core.pos[0] = env.core.landing_cells[0]
    _, _, terminated, _, _ = env.step(LAND)
    assert terminated
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(HOVER)
    core = make_core(num_envs=2)
    core.done[1] = True
    with pytest.raises(RuntimeError, match=r"env\(s\) \[1\] stepped after"):
        act(core, HOVER)


def test_unknown_map_name_lists_the_shipped_maps():
    with pytest.raises(MapError, match="unknown map name 'atlantis'.*urban, industrial, mahan, metropolis"):
        GridCoverageEnv(TaskConfig(map="atlantis"))


def test_bad_task_parameters_name_the_parameter():
    with pytest.raises(ValueError, match="battery_range"):
        TaskConfig(battery_range=(10, 5))
    with pytest.raises(ValueError, match="local_size must be a positive odd number, got 4"):
        TaskConfig(local_size=4)
    with pytest.raises(TypeError, match=r"unknown task parameter\(s\) \['batery'\]"):
        TaskConfig().with_overrides(batery=3)


def test_vector_copy_returns_arrays_of_its_own_and_no_copy_the_buffers():
    config = TaskConfig(map="urban", battery_range=(20, 40))
    fresh, shared = GridCoverageVectorEnv(3, config), GridCoverageVectorEnv(3, config, copy=False)
    kept, _ = fresh.reset(seed=4)
    before = {key: value.copy() for key, value in kept.items()}
    buffers, _ = shared.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(30):
        actions = rng.integers(0, 6, size=3)
        new, *_ = fresh.step(actions)
        same, *_ = shared.step(actions)
        for key in new:
            np.testing.assert_array_equal(new[key], same[key], err_msg=key)
            assert not np.shares_memory(new[key], kept[key]) and same[key] is buffers[key]
            np.testing.assert_array_equal(kept[key], before[key], err_msg=key)


def test_metrics_of_one_env_equal_its_row_of_the_batched_metrics():
    core = GridCore(TaskConfig(map="urban", battery_range=(20, 40)), 4, seed=2)
    core.reset()
    rng = np.random.default_rng(3)
    for _ in range(25):
        core.step(rng.integers(0, core.num_actions, size=4), active=~core.done)
        batched = core.metrics()
        for env in range(4):
            one = core.metrics_of(env)
            # The one env's metrics add its start as the (row, col) pair; the batch has it as two columns.
            assert one.pop("start_cell") == (one["start_row"], one["start_col"])
            assert one.keys() == batched.keys() and "steps_to_0.55" in one
            for key, value in one.items():
                assert type(value) is type(batched[key][env].item()) and value == batched[key][env], key
