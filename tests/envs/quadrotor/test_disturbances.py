"""The quadrotor task's hooks and the robustness disturbances: measurable, seeded, composable."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from hrgl_bench.envs.config import Action, task_config_for_map  # noqa: E402
from hrgl_bench.envs.quadrotor.disturbances import (  # noqa: E402
    VARIANTS,
    MassScale,
    PositionNoise,
    ThrustScale,
    WindGusts,
    apply_disturbances,
    variant,
)
from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask  # noqa: E402

# Two moves and two hovers from the start pad: enough flight for every disturbance to show.
ACTIONS = (Action.NORTH, Action.NORTH, Action.HOVER, Action.HOVER)


def _task(disturbances=(), seed: int = 3) -> QuadrotorCoverageTask:
    task = QuadrotorCoverageTask(task_config_for_map("urban", battery_range=(30, 30)), seed=0)
    apply_disturbances(task, disturbances, seed)
    task.reset()
    return task


def _fly(task: QuadrotorCoverageTask) -> dict:
    for action in ACTIONS:
        task.step(np.array([int(action)]))
    m = task.metrics_of(0)
    return {"position": task.follower.position, "energy": m["energy"], "time": m["flight_time"],
            "battery": m["battery"], "termination": m["termination"]}


@pytest.fixture(scope="module")
def nominal() -> dict:
    return _fly(_task())


def test_tick_and_reset_hooks_run_at_their_moments():
    task = _task()
    ticks, resets = [], []
    task.tick_hooks.append(lambda t: ticks.append(float(t.data.time)))
    task.reset_hooks.append(lambda t: resets.append(int(t.pos[0])))
    task.reset()
    assert len(resets) == 1 and resets[0] == int(task.pos[0])
    task.step(np.array([int(Action.HOVER)]))
    # One call per control tick, before the tick's physics: the first sees t = 0.
    assert len(ticks) == round(task.data.time / task.tick) and ticks[0] == 0.0


def test_hooks_that_do_nothing_leave_the_flight_unchanged(nominal):
    task = _task()
    task.tick_hooks.append(lambda t: None)
    hooked = _fly(task)
    np.testing.assert_array_equal(hooked["position"], nominal["position"])
    assert hooked["energy"] == nominal["energy"]


def test_position_error_moves_the_vehicle_and_the_observed_cell():
    task = _task()
    start_cell = task.cell_of(0)
    error = np.array([0.3, -0.2, 0.0]) * task.map.cell_size
    task.position_error[:] = error
    task.step(np.array([int(Action.HOVER)]))
    target = np.array([*task.frame.cell_to_xy(*start_cell), task.quad.altitude])
    # The controller holds the estimate on the cell centre, so the true vehicle sits off it by -error.
    np.testing.assert_allclose(task.follower.position, target - error, atol=0.2)
    np.testing.assert_allclose(task.estimated_position(), target, atol=0.2)
    assert task.cell_of(0) == start_cell


def test_the_observed_cell_is_the_estimates():
    task = _task()
    north = np.array([0.0, 0.6 * task.map.cell_size, 0.0])  # the estimate says one row further north
    task.reset_hooks.append(lambda t: t.position_error.__setitem__(slice(None), north))
    task.reset()
    start_cell = task.frame.xy_to_cell(*task.follower.position[:2])
    assert task.cell_of(0) == (start_cell[0] - 1, start_cell[1])
    task.step(np.array([int(Action.HOVER)]))  # holds the centre of the cell it believes it is in
    believed = np.array([*task.frame.cell_to_xy(start_cell[0] - 1, start_cell[1]), task.quad.altitude])
    np.testing.assert_allclose(task.follower.position, believed - north, atol=0.2)
    assert task.cell_of(0) == (start_cell[0] - 1, start_cell[1])


def test_wind_pushes_the_vehicle_deterministically(nominal):
    wind = WindGusts(mean_speed=8.0, heading=0.0)
    task = _task([wind])
    force = task.data.xfrc_applied[task.follower.binding.body_id]
    assert force[0] > 0 and abs(force[0]) > 5 * abs(force[1])  # blowing east, with gusts
    flown = _fly(task)
    assert not np.allclose(flown["position"], nominal["position"], atol=0.01)
    again = _fly(_task([wind]))
    np.testing.assert_array_equal(again["position"], flown["position"])
    other = _fly(_task([wind], seed=4))
    assert not np.array_equal(other["position"], flown["position"])


def test_wind_force_is_quadratic_drag_of_the_gusting_wind():
    calm = WindGusts(mean_speed=5.0, gust_std=0.0, heading=math.pi / 2)
    task = _task([calm])
    force = task.data.xfrc_applied[task.follower.binding.body_id, :3]
    expected = 0.5 * task.quad.vehicle.air_density * calm.drag_area * 25.0
    np.testing.assert_allclose(force, (0.0, expected, 0.0), atol=1e-9)


@pytest.mark.parametrize("disturbance", [MassScale(1.2), ThrustScale(0.85)])
def test_model_errors_cost_energy_and_keep_the_controller_nominal(nominal, disturbance):
    task = _task([disturbance])
    mass_before = task.follower.binding.mass
    flown = _fly(task)
    assert task.follower.binding.mass == mass_before  # the controller's model is not told
    assert flown["energy"] > 1.1 * nominal["energy"] * flown["time"] / nominal["time"]
    assert flown["battery"] < nominal["battery"]
    assert flown["termination"] == ""
    np.testing.assert_array_equal(_fly(_task([disturbance]))["position"], flown["position"])


def test_mass_and_thrust_scale_the_compiled_model():
    base = _task()
    heavy = _task([MassScale(1.2)])
    body = base.follower.binding.body_id
    assert heavy.model.body_mass[body] == pytest.approx(1.2 * base.model.body_mass[body])
    np.testing.assert_allclose(heavy.model.body_inertia[body], 1.2 * base.model.body_inertia[body])
    weak = _task([ThrustScale(0.85)])
    rotors = base.follower.binding.actuator_ids
    np.testing.assert_allclose(weak.model.actuator_gear[rotors], 0.85 * base.model.actuator_gear[rotors])


def test_position_noise_wanders_smoothly_and_is_seeded(nominal):
    noise = PositionNoise(std_cells=0.3)
    task = _task([noise])
    errors = []
    task.tick_hooks.append(lambda t: errors.append(t.position_error.copy()))
    flown = _fly(task)
    errors = np.array(errors)
    assert np.all(errors[:, 2] == 0.0) and np.abs(errors[:, :2]).max() > 0.05
    # Smooth: the per-tick change is far below the error itself.
    assert np.abs(np.diff(errors[:, :2], axis=0)).max() < 0.05 * task.map.cell_size
    assert not np.allclose(flown["position"], nominal["position"], atol=0.01)
    np.testing.assert_array_equal(_fly(_task([noise]))["position"], flown["position"])


def test_disturbances_compose_with_independent_streams():
    both = _task([WindGusts(), PositionNoise()])
    assert len(both.tick_hooks) == 2 and len(both.reset_hooks) == 2
    wind_only = _task([WindGusts()])
    # Each disturbance draws from its own stream: adding one does not change the other's draws.
    body = both.follower.binding.body_id
    np.testing.assert_array_equal(both.data.xfrc_applied[body], wind_only.data.xfrc_applied[body])


def test_variants_are_named_and_labelled():
    assert list(VARIANTS) == ["nominal", "wind", "mass", "thrust", "noise"]
    assert variant("mass").label == "mass +20%" and variant("thrust").label == "thrust -15%"
    assert variant("nominal").disturbances == ()
    with pytest.raises(ValueError, match="unknown robustness variant 'gale'.*valid: nominal, wind"):
        variant("gale")


@pytest.mark.parametrize("build,match", [
    (lambda: MassScale(0.0), "factor must be a positive"),
    (lambda: ThrustScale(float("nan")), "factor must be a positive"),
    (lambda: WindGusts(mean_speed=-1.0), "mean_speed must be >= 0"),
    (lambda: WindGusts(gust_time=0.0), "gust_time must be a positive"),
    (lambda: PositionNoise(std_cells=-0.1), "std_cells must be a positive"),
])
def test_bad_parameters_are_refused(build, match):
    with pytest.raises(ValueError, match=match):
        build()
