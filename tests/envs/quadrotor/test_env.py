"""The quadrotor coverage task: sensing against the grid, episode rules, energy, faults, interfaces, benchmark."""


import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hrgl_bench.agents.base import GridState
from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.envs.config import Action, TaskConfig, task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.grid.env import GridCoverageEnv
from hrgl_bench.envs.quadrotor import MapFrame, SceneParams, build_scene
from hrgl_bench.envs.quadrotor.avoidance import AvoidanceParams
from hrgl_bench.envs.quadrotor.config import Outcome, QuadrotorConfig
from hrgl_bench.envs.quadrotor.energy import calibrate_flight
from hrgl_bench.envs.quadrotor.env import QuadrotorCoverageEnv
from hrgl_bench.envs.quadrotor.registration import quadrotor_env_id
from hrgl_bench.envs.quadrotor.sensing import CameraModel, CameraSensor
from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask
from hrgl_bench.experiment.evaluate import run_episodes
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.loader import load_map, parse_map_text
from hrgl_bench.maps.shipped import SHIPPED_MAPS
from hrgl_bench.maps.visibility import visible_mask

NOMINAL = QuadrotorConfig().altitude

# A corridor between two long walls (15 m and 20 m high) that end before the east edge, targets everywhere.
STRIP_MAP = """\
name: strip
cell_size: 10
---
TTTTTTTTTTTTTTTT
TTTTTTTTTTTTT...
3333333333333...
TTTTTTTTTTTTTTTT
LTTTTTTTTTTTTTTT
TTTTTTTTTTTTTTTT
4444444444444...
TTTTTTTTTTTTT...
TTT#TTTTTTTTTTTT
"""

# A pad with a free cell east of it, a building two cells east, a no-fly zone north and a low (5 m) building.
YARD_MAP = """\
name: yard
cell_size: 10
---
TNNTTT.T
TL.##..T
TT.##..1
TTTTTT.T
"""


def strip_map() -> GridMap:
    return parse_map_text(STRIP_MAP)


def yard_task(**quad) -> QuadrotorCoverageTask:
    config = TaskConfig(map="yard", battery_range=(30, 30), global_pool=2)
    task = QuadrotorCoverageTask(config, QuadrotorConfig(**quad), seed=0, gmap=parse_map_text(YARD_MAP))
    task.reset()
    return task


def rendering_available() -> bool:
    import mujoco  # after hrgl_bench.envs.quadrotor, which picks a headless GL backend first

    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    try:
        renderer = mujoco.Renderer(model, 16, 16)
    except Exception:  # noqa: BLE001 - any GL backend failure means: no rendering on this machine
        return False
    renderer.close()
    return True


needs_gl = pytest.mark.skipif(not rendering_available(), reason="no OpenGL backend for mujoco.Renderer")


@pytest.fixture(scope="module")
def urban_task() -> QuadrotorCoverageTask:
    task = QuadrotorCoverageTask(task_config_for_map("urban"), seed=0)
    task.reset()
    return task


def scene_sensor(gmap: GridMap, draw_targets: bool = False, max_rings: int = 2) -> tuple[CameraSensor, MapFrame]:
    import mujoco

    scene = build_scene(gmap, SceneParams(draw_targets=draw_targets))
    model = scene.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, scene.airframe_body)
    camera = CameraModel.matching_grid(gmap.cell_size, 2, NOMINAL)
    sensor = CameraSensor(model, data, gmap, scene.frame, camera, max_rings, body,
                          QuadrotorConfig().corner_tolerance * gmap.cell_size)
    return sensor, scene.frame


# --- footprint and line of sight ---------------------------------------------------------------------------


def test_footprint_is_the_grid_square_around_the_nominal_altitude():
    camera = CameraModel.matching_grid(10.0, 2, NOMINAL)
    assert camera.half_width(NOMINAL) == pytest.approx(25.0)
    for height in np.linspace(0.8 * NOMINAL, 1.199 * NOMINAL, 9):
        assert camera.rings(height) == 2
    assert camera.rings(0.79 * NOMINAL) == 1 and camera.rings(1.21 * NOMINAL) == 3 and camera.rings(0.0) == 0
    assert CameraModel.matching_grid(10.0, 1, NOMINAL).rings(NOMINAL) == 1


@pytest.mark.parametrize("name", ["urban", "industrial"])
def test_ray_cast_sight_equals_the_grid_from_every_cell_centre(name):
    gmap = load_map(name)
    sensor, frame = scene_sensor(gmap)
    rng = np.random.default_rng(0)
    for row, col in zip(*np.nonzero(~gmap.obstacle), strict=True):
        x, y = frame.cell_to_xy(row, col)
        expected = visible_mask(gmap, row, col, 2)
        assert np.array_equal(sensor.visible_mask(np.array([x, y, NOMINAL]), row, col, 2), expected), (row, col)
        # Within the arrival tolerance of the centre, and a few centimetres up or down, nothing changes.
        dx, dy, dz = rng.uniform(-0.25, 0.25, 3) * (1, 1, 0.2)
        seen = sensor.visible_mask(np.array([x + dx, y + dy, NOMINAL + dz]), row, col, 2)
        assert np.array_equal(seen, expected), (row, col, dx, dy)


def test_sight_passes_between_diagonal_corners_and_is_blocked_by_walls():
    gmap = parse_map_text("L..T.\n.#...\n..#..\n.###.\n.T.T.\n", validate=False)
    sensor, frame = scene_sensor(gmap)
    x, y = frame.cell_to_xy(2, 1)
    seen = sensor.visible_mask(np.array([x, y, NOMINAL]), 2, 1, 2)
    assert np.array_equal(seen, visible_mask(gmap, 2, 1, 2))
    assert seen[1, 2] and seen[3, 0]  # diagonal corner touches do not block
    x, y = frame.cell_to_xy(0, 2)
    seen = sensor.visible_mask(np.array([x, y, NOMINAL]), 0, 2, 2)
    assert np.array_equal(seen, visible_mask(gmap, 0, 2, 2)) and not seen[2, 2] and not seen[1, 1]


def test_no_fly_volumes_markings_and_the_vehicle_do_not_block_sight():
    gmap = parse_map_text(YARD_MAP)
    sensor, frame = scene_sensor(gmap, draw_targets=True)
    # From (1, 2) the view north-west crosses the NFZ volume, and every view crosses target markings.
    x, y = frame.cell_to_xy(1, 2)
    seen = sensor.visible_mask(np.array([x, y, NOMINAL]), 1, 2, 2)
    assert seen[0, 1] and seen[0, 0] and np.array_equal(seen, visible_mask(gmap, 1, 2, 2))
    # The vehicle standing at the scene's start pad has its geoms around the ray origin.
    x, y = frame.cell_to_xy(1, 1)
    seen = sensor.visible_mask(np.array([x, y, 0.1]), 1, 1, 0)
    assert seen[1, 1]


def test_sight_is_three_dimensional_above_a_low_roof():
    gmap = parse_map_text("L1T\n...\n", validate=False)
    sensor, frame = scene_sensor(gmap, max_rings=2)
    x, y = frame.cell_to_xy(0, 0)
    assert not sensor.visible_mask(np.array([x, y, NOMINAL]), 0, 0, 2)[0, 2]  # below the 5 m roof: blocked
    assert sensor.visible_mask(np.array([x, y, 30.0]), 0, 0, 2)[0, 2]  # from 30 m the ray clears the roof


# --- coverage in flight equals the grid's ----------------------------------------------------------------


def test_straight_flight_over_a_strip_covers_what_the_grid_covers():
    gmap = strip_map()
    config = TaskConfig(map="strip", battery_range=(40, 40), global_pool=3)
    grid = GridCore(config, 1, seed=0, gmap=gmap)
    quad = QuadrotorCoverageTask(config, seed=0, gmap=gmap)
    grid.reset()
    quad.reset()
    assert quad.cell_of(0) == grid.cell_of(0) == (4, 0)
    for _ in range(14):
        grid_step = grid.step(np.array([Action.EAST]))
        quad_step = quad.step(np.array([Action.EAST]))
        assert quad.cell_of(0) == grid.cell_of(0)
        assert np.array_equal(quad.coverage.uncovered_map(0), grid.coverage.uncovered_map(0))
        assert quad_step.newly_covered[0] == grid_step.newly_covered[0]
        assert quad_step.reward[0] == pytest.approx(grid_step.reward[0])
    assert quad.coverage.milestone_step[0].tolist() == grid.coverage.milestone_step[0].tolist()


def test_nothing_is_seen_before_the_first_action_and_hover_sees_the_start(urban_task):
    task = urban_task
    task.reset()
    assert task.coverage.covered[0] == 0
    task.step_one(Action.HOVER)
    grid = GridCore(task.config, 1, seed=0)
    grid.seed(0)
    grid.reset()
    grid.step_one(Action.HOVER)
    assert np.array_equal(task.coverage.uncovered_map(0), grid.coverage.uncovered_map(0))


def test_reference_planners_fly_the_grid_episode(urban_task):
    task = urban_task
    task.seed(5)
    quad = run_episodes(make_reference_policy("greedy"), task, 1)
    grid = run_episodes(make_reference_policy("greedy"), GridCore(task.config, 1, seed=5), 1)
    assert isinstance(task, GridState)
    for key in ("coverage", "landed", "steps", "safety_activations", "steps_to_0.55"):
        assert quad.records[0][key] == grid.records[0][key], key
    assert quad.records[0]["landed"] and quad.records[0]["battery"] >= grid.records[0]["battery"]


def test_episode_draws_match_the_grid_core():
    config = task_config_for_map("urban", random_targets=True)
    quad = QuadrotorCoverageTask(config, seed=11)
    grid = GridCore(config, 1, seed=11)
    for _ in range(3):
        quad.reset()
        grid.reset()
        assert quad.battery[0] == grid.battery[0] and quad.pos[0] == grid.pos[0]
        assert np.array_equal(quad.coverage.target_map(0), grid.coverage.target_map(0))


def test_action_masks_follow_the_grids_rule_on_the_flown_cell_and_battery():
    config = task_config_for_map("urban", action_mask="return")
    env = QuadrotorCoverageEnv(config)
    _, info = env.reset(seed=3)
    grid = GridCore(config, 1, seed=3)
    grid.reset()
    task = env.task
    assert task.pos[0] == grid.pos[0]
    np.testing.assert_array_equal(info["action_mask"], grid.action_masks()[0])
    for _ in range(3):
        action = int(np.flatnonzero(info["action_mask"][:4])[0])
        _, _, _, _, info = env.step(action)
        # The rule on the cell the vehicle is in, with the battery in whole grid actions.
        expected = grid.masker(task.pos, np.floor(task.battery))[0]
        np.testing.assert_array_equal(info["action_mask"], expected)
        np.testing.assert_array_equal(env.action_masks(), expected)
    env.close()


# --- episode rules -----------------------------------------------------------------------------------------


def test_landing_on_the_start_pad_ends_the_episode(urban_task):
    task = urban_task
    task.reset()
    reward, terminated, truncated = task.step_one(Action.LAND)
    info = task.metrics_of(0)
    assert terminated and not truncated and reward == 0.0
    assert info["landed"] and not info["crashed"] and info["termination"] == "landed"
    assert task.coverage.covered[0] == 0  # the camera is off during a landing, as on the grid
    with pytest.raises(RuntimeError):
        task.step_one(Action.HOVER)


def test_refused_actions_hold_and_count_as_safety_activations():
    task = yard_task()
    start = task.cell_of(0)
    reward, terminated, _ = task.step_one(Action.NORTH)  # into the NFZ
    assert task.cell_of(0) == start and task.safety_activations[0] == 1 and not terminated
    rewards = task.config.reward
    newly = int(task.coverage.covered[0])
    assert reward == pytest.approx(rewards.step + rewards.blocked + rewards.coverage * newly)
    task.step_one(Action.EAST)
    assert task.cell_of(0) == (1, 2) and task.safety_activations[0] == 1
    task.step_one(Action.EAST)  # into the building
    assert task.cell_of(0) == (1, 2) and task.safety_activations[0] == 2
    _, terminated, _ = task.step_one(Action.LAND)  # off the pad
    assert task.safety_activations[0] == 3 and not terminated
    assert task.nfz_entries[0] == 0 and abs(task._xyz[2] - NOMINAL) < 0.05


def test_flying_into_a_building_is_a_crash():
    # A vehicle without obstacle avoidance (with it, the follower stops short: test_avoidance.py).
    task = yard_task(action_mode="waypoint", avoidance=AvoidanceParams(enabled=False))
    reward, terminated, _ = task.step_one(np.array([1.0, 0.0, 0.0], dtype=np.float32))  # two cells east: a wall
    info = task.metrics_of(0)
    assert terminated and info["termination"] == "collision" and info["crashed"]
    rewards = task.config.reward
    assert reward == pytest.approx(rewards.crash + rewards.step + rewards.coverage * int(task.coverage.covered[0]))


def test_touching_the_ground_off_a_pad_is_a_crash_and_on_a_pad_too_fast_is_a_hard_landing():
    task = yard_task(action_mode="waypoint")
    _, terminated, _ = task.step_one(np.array([0.0, -0.5, -1.0]))  # one cell south, down to the ground
    assert terminated and task.outcome is Outcome.GROUND and task.crashed[0]
    task = yard_task(landing_depth=2.0)  # aim 2 m below the ground: it arrives at the full descent rate
    _, terminated, _ = task.step_one(Action.LAND)
    assert terminated and task.outcome is Outcome.HARD_LANDING and task.crashed[0] and not task.landed[0]


def test_a_soft_waypoint_descent_onto_the_pad_lands():
    task = yard_task(action_mode="waypoint")
    _, terminated, _ = task.step_one(np.array([0.0, 0.0, -1.0]))
    assert terminated and task.outcome is Outcome.LANDED and task.landed[0]


@pytest.mark.parametrize("terminal", [False, True])
def test_no_fly_zone_entries_are_counted_and_optionally_end_the_episode(terminal):
    task = yard_task(action_mode="waypoint", nfz_terminates=terminal)
    _, terminated, _ = task.step_one(np.array([0.0, 0.5, 0.0]))  # one cell north, into the NFZ
    assert task.nfz_entries[0] == 1
    assert terminated == terminal and (task.outcome is Outcome.NFZ) == terminal


def test_an_empty_battery_in_the_air_is_a_crash():
    config = TaskConfig(map="yard", battery_range=(1, 1), global_pool=2)
    task = QuadrotorCoverageTask(config, seed=0, gmap=parse_map_text(YARD_MAP))
    task.reset()
    _, terminated, _ = task.step_one(Action.HOVER)
    assert not terminated and 0.0 < task.battery[0] < 0.2
    reward, terminated, _ = task.step_one(Action.HOVER)
    assert terminated and task.outcome is Outcome.BATTERY and task.crashed[0] and task.battery[0] == 0.0
    assert reward <= task.config.reward.crash + task.config.reward.step + 1e-9


def test_max_steps_truncates():
    task = QuadrotorCoverageTask(TaskConfig(map="yard", max_steps=2, global_pool=2), gmap=parse_map_text(YARD_MAP))
    task.reset()
    assert task.step_one(Action.HOVER)[1:] == (False, False)
    assert task.step_one(Action.HOVER)[1:] == (False, True) and task.outcome is Outcome.MAX_STEPS


# --- energy, battery units and flight ----------------------------------------------------------------------


def test_battery_units_are_grid_actions(urban_task):
    task = urban_task
    cal = calibrate_flight(task.quad, float(task.map.cell_size))
    assert cal.unit_energy == max(cal.move_energy, cal.hover_energy, cal.land_energy)
    hover_power = task.energy.hover_power(task.quad.vehicle)
    assert 80.0 < hover_power < 250.0  # a 1.25 kg quadrotor: about 100-200 W/kg
    assert cal.hover_energy == pytest.approx(hover_power * cal.step_period, rel=0.02)
    assert 2.0 < cal.step_period < 6.0  # 10 m at a 5 m/s speed limit, accelerating and settling
    task.reset()
    full = float(task.battery[0])
    obs = task.observe()
    assert obs["battery"][0, 0] == pytest.approx(full / task.config.battery_range[1])
    costs = []
    for action in (Action.HOVER, Action.NORTH, Action.SOUTH, Action.SOUTH, Action.LAND):
        before = float(task.battery[0])
        task.step_one(action)
        costs.append(before - float(task.battery[0]))
    # A move that starts with speed left over from the last one (within the arrival tolerance) can cost a
    # little more than the reference move.
    assert all(0.6 < cost <= 1.02 for cost in costs) and np.mean(costs) <= 1.0, costs


def test_hover_holds_the_nominal_altitude(urban_task):
    task = urban_task
    task.reset()
    heights = []
    # A tick hook sees every control tick (a hooked flight is the unhooked one: quadrotor/test_disturbances.py).
    task.tick_hooks.append(lambda t: heights.append(float(t._xyz[2])))
    try:
        for _ in range(3):
            task.step_one(Action.HOVER)
    finally:
        task.tick_hooks.clear()
    assert len(heights) == 3 * task.hold_ticks
    assert np.abs(np.array(heights) - NOMINAL).max() < 0.05
    assert np.abs(task.observe()["vehicle"][0, 7:]).max() < 0.05  # at rest


def test_waypoint_targets_are_relative_bounded_and_clamped_to_the_map():
    task = yard_task(action_mode="waypoint")
    start = task._xyz.copy()
    task.step_one(np.array([0.0, -0.5, 0.5]))  # one cell south, 2 m up
    assert np.allclose(task._xyz, start + [0.0, -10.0, 0.5 * NOMINAL], atol=0.3)
    task.step_one(np.array([-1.0, 0.0, 0.0]))  # 20 m west from column 1: clamped to column 0's centre
    x0, _ = task.frame.cell_to_xy(0, 0)
    assert task._xyz[0] == pytest.approx(x0, abs=0.3) and task.cell_of(0) == (2, 0)


# --- bad input and faults ----------------------------------------------------------------------------------


@pytest.mark.parametrize("action", [float("nan"), float("inf"), 6, -1, 1.5, True, "1", None])
def test_bad_discrete_actions_raise(urban_task, action):
    urban_task.reset()
    with pytest.raises(ValueError, match="action"):
        urban_task.step_one(action)


@pytest.mark.parametrize("action", [[float("nan"), 0, 0], [0, float("inf"), 0], [1.5, 0, 0], [0, 0], "up"])
def test_bad_waypoint_actions_raise(action):
    task = yard_task(action_mode="waypoint")
    with pytest.raises(ValueError, match="action"):
        task.step_one(action)


def assert_sound_observation(env: QuadrotorCoverageEnv, obs: dict) -> None:
    assert all(np.isfinite(v).all() for v in obs.values())
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("value", [np.nan, 1e6, np.inf])
def test_injected_bad_velocity_ends_the_episode_without_nan_observations(value):
    env = QuadrotorCoverageEnv(task_config_for_map("urban"))
    env.reset(seed=0)
    env.step(Action.HOVER)
    env.task.data.qvel[:3] = value
    obs, reward, terminated, truncated, info = env.step(Action.EAST)
    assert truncated and not terminated and info["termination"] == "diverged" and info["divergence"]
    assert_sound_observation(env, obs)
    with pytest.raises(RuntimeError):
        env.step(Action.HOVER)
    obs, info = env.reset()
    assert info["termination"] == "" and not info["divergence"]
    assert_sound_observation(env, obs)


def test_a_simulation_diverging_mid_flight_is_caught_at_the_next_control_tick():
    env = QuadrotorCoverageEnv(task_config_for_map("urban"))
    env.reset(seed=0)
    task = env.task
    calls = {"n": 0}

    def poison(t) -> None:
        calls["n"] += 1
        if calls["n"] == 20:
            t.data.qvel[:] = np.nan  # the controller then commands NaN thrusts, and MuJoCo rejects the state

    task.tick_hooks.append(poison)
    obs, _, terminated, truncated, info = env.step(Action.EAST)
    assert truncated and info["termination"] == "diverged" and "MuJoCo warning" in info["divergence"]
    assert calls["n"] == 20 and np.isfinite(info["battery"]) and np.isfinite(info["energy"])
    assert_sound_observation(env, obs)


def test_same_seed_same_flight():
    plans = {"discrete": [Action.HOVER, Action.NORTH, Action.EAST, Action.SOUTH],
             "waypoint": [np.array(a, dtype=np.float32) for a in ((0.3, 0.4, 0.1), (-0.5, 0.2, 0.0), (0.1, -0.6, 0.2))]}

    def rollout(mode: str) -> list:
        env = QuadrotorCoverageEnv(task_config_for_map("urban"), action_mode=mode)
        out = [env.reset(seed=3)]
        out += [env.step(action) for action in plans[mode]]
        return out

    for mode in plans:
        first, second = rollout(mode), rollout(mode)
        for a, b in zip(first, second, strict=True):
            for x, y in zip(a, b, strict=True):
                if isinstance(x, dict):
                    assert x.keys() == y.keys()
                    assert all(np.array_equal(x[k], y[k]) for k in x)
                else:
                    assert x == y


# --- interfaces --------------------------------------------------------------------------------------------


def test_observation_has_the_grid_layout_plus_the_vehicle_state():
    quad = QuadrotorCoverageEnv(task_config_for_map("industrial"))
    grid = GridCoverageEnv(task_config_for_map("industrial"))
    assert set(quad.observation_space.spaces) == set(grid.observation_space.spaces) | {"vehicle"}
    for key, space in grid.observation_space.spaces.items():
        assert quad.observation_space[key] == space, key
    assert quad.observation_space["vehicle"].shape == (13,)
    assert quad.action_space == grid.action_space
    obs, _ = quad.reset(seed=2)
    grid_obs, _ = grid.reset(seed=2)
    for key in grid_obs:
        assert np.array_equal(obs[key], grid_obs[key]), key  # same start, same maps


@pytest.mark.parametrize("mode", ["discrete", "waypoint"])
def test_gymnasium_env_checker(mode):
    env = gym.make(quadrotor_env_id("urban"), action_mode=mode).unwrapped
    check_env(env, skip_render_check=not rendering_available())
    env.close()


def test_registered_for_every_shipped_map():
    for name in SHIPPED_MAPS:
        env = gym.make(quadrotor_env_id(name))
        obs, info = env.reset(seed=0)
        assert env.unwrapped.map.name.lower() == name and info["battery"] > 0
        assert env.observation_space.contains(obs)
        env.close()


@needs_gl
def test_render_is_the_top_camera_with_covered_targets_recoloured():
    env = gym.make(quadrotor_env_id("urban"), render_mode="rgb_array")
    env.reset(seed=0)
    task = env.unwrapped.task
    planner = make_reference_policy("greedy")
    planner.begin_episodes(task, np.array([0]))
    while not task.coverage.covered[0]:
        env.step(int(planner.act(task.observe(), task)[0]))
    frame = env.render()
    height, width = env.unwrapped.quadrotor.render_size
    assert frame.shape == (height, width, 3) and frame.dtype == np.uint8 and frame.std() > 1
    ids = task.scene.target_geom_ids(task.model)
    covered = task.coverage.target_map(0) & ~task.coverage.uncovered_map(0)
    params = task.scene.params
    assert covered.any()
    assert np.allclose(task.model.geom_rgba[ids[covered]], params.covered_rgba)
    assert np.allclose(task.model.geom_rgba[ids[task.coverage.uncovered_map(0)]], params.target_rgba)
    env.close()


@needs_gl
def test_render_hides_the_cells_that_are_not_this_episodes_random_targets():
    env = QuadrotorCoverageEnv(task_config_for_map("urban", random_targets=True), render_mode="rgb_array")
    env.reset(seed=1)
    env.render()
    task = env.task
    ids = task.scene.target_geom_ids(task.model)
    off = (ids >= 0) & ~task.coverage.target_map(0)
    assert off.any() and np.all(task.model.geom_rgba[ids[off], 3] == 0)
    env.close()
