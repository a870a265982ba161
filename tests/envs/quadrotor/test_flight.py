"""The compiled flight loop: MuJoCo's C step called from numba, the contact sensor and the loop's events."""

import os
from pathlib import Path

import mujoco
import numpy as np
import pytest
from numba import njit

from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.quadrotor import flight, load_vehicle_mjcf
from hrgl_bench.envs.quadrotor.flight import airframe_contact_sensor
from hrgl_bench.envs.quadrotor.native import call_mj_step, mj_step_address, simulation_handles
from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask
from hrgl_bench.envs.quadrotor.vehicle import AIRFRAME_BODY


@njit
def _steps(handles: np.ndarray, n: int) -> None:
    for _ in range(n):
        call_mj_step(handles[0], handles[1], handles[2])


def _falling_vehicle() -> tuple[mujoco.MjModel, mujoco.MjData]:
    root = load_vehicle_mjcf()
    root.worldbody.add("geom", name="ground", type="plane", size=[5, 5, 1])
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    data = mujoco.MjData(model)
    data.qpos[2] = 1.0
    data.qvel[3:6] = (0.3, -0.2, 0.1)  # tumbling, so the fall exercises more than one axis
    return model, data


def test_compiled_step_is_mujocos_own_step_bit_for_bit():
    model, reference = _falling_vehicle()
    _, compiled = _falling_vehicle()
    for _ in range(400):
        mujoco.mj_step(model, reference)
    _steps(np.array(simulation_handles(model, compiled), dtype=np.int64), 400)
    assert reference.ncon > 0  # it fell onto the ground within the run
    np.testing.assert_array_equal(compiled.qpos, reference.qpos)
    np.testing.assert_array_equal(compiled.qvel, reference.qvel)
    assert compiled.time == reference.time and compiled.ncon == reference.ncon


def test_the_library_found_is_the_loaded_one():
    # Stepping a model made by the bindings through the address works only if both share one MuJoCo: the address
    # must lie in the executable mapping of the libmujoco this process loaded for the bindings (/proc/self/maps).
    mujoco.MjModel.from_xml_string("<mujoco/>")  # the bindings' library is certainly loaded
    address = mj_step_address()
    package_dir = os.path.realpath(os.path.dirname(mujoco.__file__))
    mapped = []
    for line in Path("/proc/self/maps").read_text().splitlines():
        fields = line.split()
        if len(fields) >= 6 and "x" in fields[1] and "libmujoco" in os.path.basename(fields[5]):
            low, high = (int(v, 16) for v in fields[0].split("-"))
            mapped.append((low, high, os.path.realpath(fields[5])))
    assert mapped, "no libmujoco is mapped into this process"
    assert any(low <= address < high and path.startswith(package_dir) for low, high, path in mapped), (address, mapped)


def test_the_contact_sensor_reports_airframe_contacts():
    model, data = _falling_vehicle()
    adr = airframe_contact_sensor(model, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, AIRFRAME_BODY))
    touched = []
    for _ in range(400):
        mujoco.mj_step(model, data)
        touched.append((data.ncon > 0, data.sensordata[adr] > 0))
    assert all(found == contact for contact, found in touched)
    assert any(contact for contact, _ in touched) and not touched[0][0]


def test_a_vehicle_without_the_contact_sensor_is_refused_by_name():
    root = load_vehicle_mjcf()
    for sensor in root.sensor.all_children():
        sensor.remove()
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, AIRFRAME_BODY)
    with pytest.raises(ValueError, match="no <contact body1='airframe' data='found'/> sensor"):
        airframe_contact_sensor(model, body)


@pytest.fixture(scope="module")
def task() -> QuadrotorCoverageTask:
    return QuadrotorCoverageTask(task_config_for_map("urban"), seed=0)


def _seed_loop(task: QuadrotorCoverageTask) -> np.ndarray:
    state = task._loop.state
    (row, col), rings = task._cell, task._rings
    state[:] = 0.0
    state[flight.F_BATTERY] = 100.0
    state[flight.F_ROW], state[flight.F_COL], state[flight.F_RINGS] = row, col, rings
    return state


def test_a_hover_runs_its_whole_budget_without_events(task):
    task.reset()
    state = _seed_loop(task)
    ticks, events = task._loop.run(50, False)
    assert (ticks, events) == (50, 0)
    assert state[flight.F_USED] > 0 and state[flight.F_BATTERY] < 100.0
    assert task.data.time == pytest.approx(50 * task.tick)


def test_the_loop_stops_at_the_tick_that_enters_a_new_cell(task):
    task.reset()
    state = _seed_loop(task)
    row, col = task._cell
    x, y = task.frame.cell_to_xy(row, col + 1)
    task.follower.set_target((x, y, task.quad.altitude))
    ticks, events = task._loop.run(10_000, True)
    assert events == flight.EV_VIEW and 0 < ticks < 10_000
    assert (int(state[flight.F_ROW]), int(state[flight.F_COL])) == (row, col + 1)
    assert task.frame.xy_to_cell(*task._xyz[:2]) == (row, col + 1)
    ticks, events = task._loop.run(10_000, True)  # the rest of the move: it arrives at the cell's centre
    assert events == flight.EV_ARRIVED
    assert np.hypot(*(task._xyz[:2] - (x, y))) <= task.quad.arrival_tolerance


def test_an_empty_battery_is_an_event(task):
    task.reset()
    state = _seed_loop(task)
    state[flight.F_BATTERY] = 1e-9
    assert task._loop.run(50, False) == (1, flight.EV_BATTERY)
