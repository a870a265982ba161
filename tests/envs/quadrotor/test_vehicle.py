"""The quadrotor airframe, its XML parameters, the mixer and the cascaded controller in flight."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from hrgl_bench.envs.quadrotor import (
    ControllerParams,
    Mixer,
    VehicleBinding,
    VehicleParams,
    WaypointFollower,
    load_vehicle_mjcf,
    vehicle_xml_path,
)
from hrgl_bench.envs.quadrotor.vehicle import check_rotor_spin

HOVER_Z = 5.0


def compile_vehicle(params: VehicleParams | None = None) -> mujoco.MjModel:
    if params is None:
        return mujoco.MjModel.from_xml_path(str(vehicle_xml_path()))
    root = load_vehicle_mjcf(params)
    return mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())


def hovering(model: mujoco.MjModel, z: float = HOVER_Z, roll: float = 0.0,
             controller: ControllerParams | None = None) -> tuple[mujoco.MjData, WaypointFollower]:
    """The vehicle at rest at (0, 0, z), level (or rolled by ``roll`` rad), holding that point."""
    data = mujoco.MjData(model)
    data.qpos[2] = z
    data.qpos[3:7] = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
    mujoco.mj_forward(model, data)
    follower = WaypointFollower(model, data, controller)
    follower.set_target([0.0, 0.0, z], yaw=0.0)
    return data, follower


def fly(model: mujoco.MjModel, data: mujoco.MjData, follower: WaypointFollower, seconds: float) -> np.ndarray:
    """Run the closed loop; returns the (steps, 13) history of qpos (7) and qvel (6) after each step."""
    steps = int(round(seconds / model.opt.timestep))
    history = np.empty((steps, 13))
    for i in range(steps):
        follower.step()
        mujoco.mj_step(model, data)
        history[i, :7] = data.qpos[:7]
        history[i, 7:] = data.qvel[:6]
    return history


def euler(quats: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw of (N, 4) MuJoCo quaternions (w, x, y, z)."""
    w, x, y, z = quats.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return compile_vehicle()


# --- parameters and the XML -----------------------------------------------------------------------------


def test_xml_holds_the_default_parameters():
    assert VehicleParams.from_xml() == VehicleParams()


def test_changed_parameters_round_trip_through_the_xml():
    changed = dataclasses.replace(VehicleParams(), mass=1.4, inertia=(0.008, 0.0085, 0.015), arm_length=0.2,
                                  max_thrust=10.0, yaw_torque_coef=0.02, rest_height=0.15, timestep=0.004)
    root = load_vehicle_mjcf(changed)
    assert VehicleParams.from_mjcf(root) == changed
    compiled = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    binding = VehicleBinding.from_model(compiled)
    assert binding.mass == pytest.approx(1.4)
    assert binding.max_thrust == pytest.approx(10.0)
    assert np.allclose(np.hypot(*binding.rotor_xy.T), 0.2)
    assert compiled.opt.timestep == pytest.approx(0.004)
    # The skids move with rest_height, so the reference pose still stands on the ground.
    data = mujoco.MjData(compiled)
    mujoco.mj_forward(compiled, data)
    skid = mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_GEOM, "skid_left_collision")
    assert data.geom_xpos[skid, 2] - compiled.geom_size[skid, 0] == pytest.approx(0.0, abs=1e-9)


def test_mass_and_inertia_are_realistic(model):
    params = VehicleParams()
    assert 1.0 <= params.mass <= 1.5
    assert model.body_subtreemass[1] == pytest.approx(params.mass)
    assert np.allclose(model.body_inertia[1], params.inertia)
    assert 0.005 <= model.opt.timestep <= 0.01
    assert model.opt.density > 1.0 and model.opt.viscosity > 0  # air drag is MuJoCo's fluid model


def test_thrust_to_weight_ratio_is_between_2_and_4(model):
    assert 2.0 <= VehicleParams().thrust_to_weight <= 4.0
    top = model.actuator_ctrlrange[:, 1]
    ratio = top.sum() / (model.body_subtreemass[1] * -model.opt.gravity[2])
    assert 2.0 <= ratio <= 4.0
    assert np.all(model.actuator_ctrlrange[:, 0] == 0)


def test_diagonal_rotors_share_a_yaw_sign(model):
    gears = model.actuator_gear[:, 5]  # order fr, rl, fl, rr: diagonals (fr, rl) and (fl, rr)
    assert np.sign(gears[0]) == np.sign(gears[1])
    assert np.sign(gears[2]) == np.sign(gears[3])
    assert np.sign(gears[0]) != np.sign(gears[2])
    assert np.allclose(model.actuator_gear[:, :5], [0, 0, 1, 0, 0])
    for name, gear in zip(("fr", "rl", "fl", "rr"), gears, strict=True):
        site = model.actuator_trnid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"thrust_{name}"), 0]
        assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, site) == f"rotor_{name}"
        # CCW rotors (front right, rear left) push the airframe clockwise: negative yaw gear.
        assert (gear < 0) == (name in ("fr", "rl"))


@pytest.mark.parametrize("spin", [(1, -1, -1, 1), (1, 1, 1, 1), (1, 1, -1, 1), (2, 2, -2, -2)])
def test_bad_rotor_spins_are_rejected(spin):
    with pytest.raises(ValueError):
        check_rotor_spin(spin)
    with pytest.raises(ValueError):
        VehicleParams(rotor_spin=spin)


@pytest.mark.parametrize("change", [{"mass": 0.0}, {"inertia": (0.01, 0.01, 0.05)}, {"max_thrust": 2.0},
                                    {"timestep": -0.01}])
def test_invalid_parameters_are_rejected(change):
    with pytest.raises(ValueError):
        dataclasses.replace(VehicleParams(), **change)


# --- mixer ----------------------------------------------------------------------------------------------


def test_mixer_matches_the_compiled_actuators(model):
    """The wrench the mixer intends is the wrench MuJoCo's actuators apply, in an arbitrary attitude."""
    binding = VehicleBinding.from_model(model)
    mixer = Mixer.from_binding(binding)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        quat = rng.normal(size=4)
        data.qpos[3:7] = quat / np.linalg.norm(quat)
        thrust = rng.uniform(8.0, 20.0)
        torque = rng.uniform(-0.05, 0.05, size=3) * [4, 4, 1]
        data.ctrl[:] = mixer.mix(thrust, *torque)
        mujoco.mj_forward(model, data)
        rot = data.xmat[1].reshape(3, 3)
        assert np.allclose(data.qfrc_actuator[:3], rot @ [0, 0, thrust], atol=1e-9)
        assert np.allclose(data.qfrc_actuator[3:6], torque, atol=1e-9)  # free-joint torques: body frame
        assert np.allclose(mixer.wrench(data.ctrl), [thrust, *torque])


def test_mixer_gives_up_yaw_first_under_saturation(model):
    mixer = Mixer.from_binding(VehicleBinding.from_model(model))
    hover = VehicleParams().weight
    wrench = mixer.wrench(mixer.mix(hover, 0.2, -0.1, 5.0))  # far more yaw than the rotors can make
    assert wrench[:3] == pytest.approx([hover, 0.2, -0.1])
    assert 0 < wrench[3] < 5.0


def test_mixer_keeps_roll_pitch_direction_when_they_alone_saturate(model):
    mixer = Mixer.from_binding(VehicleBinding.from_model(model))
    thrusts = np.array(mixer.mix(12.0, 30.0, 10.0, 0.0))
    assert np.all(thrusts >= 0) and np.all(thrusts <= mixer.max_thrust)
    _, tau_x, tau_y, _ = mixer.wrench(thrusts)
    assert tau_y / tau_x == pytest.approx(10.0 / 30.0)


def test_positive_yaw_torque_turns_the_nose_counter_clockwise(model):
    mixer = Mixer.from_binding(VehicleBinding.from_model(model))
    data = mujoco.MjData(model)
    data.qpos[2] = HOVER_Z
    data.ctrl[:] = mixer.mix(VehicleParams().weight, 0.0, 0.0, 0.02)
    for _ in range(100):
        mujoco.mj_step(model, data)
    roll, pitch, yaw = euler(data.qpos[None, 3:7])[0]
    assert yaw > 0.05 and data.qvel[5] > 0
    assert abs(roll) < 1e-6 and abs(pitch) < 1e-6


# --- closed loop ----------------------------------------------------------------------------------------


def test_hover_holds_altitude_for_10_seconds(model):
    data, follower = hovering(model, roll=math.radians(5))  # start slightly rolled: it must level out
    history = fly(model, data, follower, 10.0)
    assert np.abs(history[:, 2] - HOVER_Z).max() < 0.05
    assert np.abs(history[:, :2]).max() < 0.1
    assert np.abs(euler(history[-1:, 3:7])).max() < 1e-3
    assert np.abs(history[-1, 7:]).max() < 1e-3


@pytest.mark.parametrize("cell_size", [10.0, 2.0])
@pytest.mark.parametrize("direction", [(1.0, 0.0), (0.0, -1.0)])
def test_one_cell_step_settles_without_entering_the_next_cell(model, cell_size, direction):
    data, follower = hovering(model)
    goal = np.array([direction[0] * cell_size, direction[1] * cell_size, HOVER_Z])
    follower.set_target(goal)
    tol_pos, tol_vel = min(0.25, 0.05 * cell_size), 0.2
    settle_limit = 6.0 if cell_size >= 10 else 3.5
    history = np.empty((0, 13))
    arrived_at = None
    while history.shape[0] * model.opt.timestep < settle_limit + 2.0:
        history = np.vstack([history, fly(model, data, follower, 0.05)])
        if arrived_at is None and follower.arrived(tol_pos, tol_vel):
            arrived_at = history.shape[0] * model.opt.timestep
    assert arrived_at is not None and arrived_at <= settle_limit
    unit = np.array([*direction, 0.0])
    along = (history[:, :3] - goal) @ unit
    # Overshoot stays within 10 % of a cell: far from the neighbouring cell, which begins half a cell on.
    assert along.max() < 0.1 * cell_size
    cross = history[:, :3] - goal - along[:, None] * unit
    assert np.abs(cross).max() < 0.05 * cell_size
    assert follower.arrived(tol_pos, tol_vel)  # still there two seconds later


@pytest.mark.parametrize("target_yaw", [math.pi / 2, -2.0])
def test_yaw_turns_as_commanded_without_roll_pitch_or_drift(model, target_yaw):
    data, follower = hovering(model)
    follower.set_target([0.0, 0.0, HOVER_Z], yaw=target_yaw)
    history = fly(model, data, follower, 4.0)
    angles = euler(history[:, 3:7])
    yaw = angles[:, 2]
    assert yaw[-1] == pytest.approx(target_yaw, abs=0.02)
    assert np.all(np.sign(target_yaw) * yaw > -1e-3)  # it turned the commanded way, not the long way round
    assert np.abs(angles[:, :2]).max() < 0.02
    assert np.abs(history[:, :3] - [0.0, 0.0, HOVER_Z]).max() < 0.05


def test_heading_command_ramps_at_the_yaw_rate_limit(model):
    params = ControllerParams(max_yaw_rate=1.0)
    data, follower = hovering(model, controller=params)
    follower.set_target([0.0, 0.0, HOVER_Z], yaw=3.0)
    fly(model, data, follower, 1.0)
    assert follower.heading_command == pytest.approx(1.0, abs=1e-9)
    assert follower.yaw == pytest.approx(1.0, abs=0.05)


def test_speed_limit_holds_on_a_long_diagonal(model):
    params = ControllerParams(max_speed_xy=3.0)
    data, follower = hovering(model, controller=params)
    follower.set_target([40.0, 30.0, HOVER_Z])
    history = fly(model, data, follower, 8.0)
    assert np.hypot(history[:, 7], history[:, 8]).max() < 3.0 * 1.03


def test_closed_loop_is_bit_identical_across_runs(model):
    def run() -> np.ndarray:
        data, follower = hovering(model)
        follower.set_target([7.0, -3.0, 8.0], yaw=1.0)
        return fly(model, data, follower, 3.0)

    assert np.array_equal(run(), run())
