"""The dm_env interface of the quadrotor task: dm_env's own test mixin, dm_control conventions, discounts."""

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from hrgl_bench.envs.config import Action, TaskConfig, task_config_for_map
from hrgl_bench.envs.quadrotor.dm_env_adapter import QuadrotorCoverageDmEnv
from hrgl_bench.envs.quadrotor.env import QuadrotorCoverageEnv
from hrgl_bench.maps.loader import parse_map_text

PAD_MAP = """\
name: pad
cell_size: 10
---
TTTTT
TTLTT
TT.TT
"""


def urban(**overrides) -> QuadrotorCoverageDmEnv:
    return QuadrotorCoverageDmEnv(task_config_for_map("urban"), seed=0, **overrides)


class DiscreteEnvironmentTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return urban()

    def make_action_sequence(self):
        # Wander, hover and land (refused off the pad, an episode end on it), then start again.
        for action in (Action.NORTH, Action.EAST, Action.HOVER, Action.LAND, Action.WEST, Action.SOUTH,
                       Action.LAND, Action.HOVER, Action.LAND):
            yield np.int64(action)


class WaypointEnvironmentTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return urban(action_mode="waypoint")

    def make_action_sequence(self):
        # Up and around, then straight down (a landing or a crash: either ends the episode), and on.
        for action in ((0.2, 0.3, 0.5), (-0.3, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 0.0, -1.0), (0.1, 0.1, 0.0)):
            yield np.array(action, dtype=np.float32)


def test_specs_are_the_gymnasium_spaces():
    env = urban()
    gym_env = QuadrotorCoverageEnv(task_config_for_map("urban"))
    spec = env.observation_spec()
    assert list(spec) == list(gym_env.observation_space.spaces)
    for key, space in gym_env.observation_space.spaces.items():
        assert spec[key].shape == space.shape and spec[key].dtype == space.dtype
        assert np.array_equal(spec[key].minimum, space.low) and np.array_equal(spec[key].maximum, space.high)
    assert env.action_spec().num_values == gym_env.action_space.n
    waypoint = urban(action_mode="waypoint").action_spec()
    assert waypoint.shape == (3,) and np.all(waypoint.minimum == -1) and np.all(waypoint.maximum == 1)


def test_dm_control_conventions():
    env = urban()
    assert env.physics.model.ptr is env.task.model and env.physics.data.ptr is env.task.data
    assert env.control_timestep() == pytest.approx(env.task.calibration.step_period)
    first = env.reset()
    x = env.physics.named.data.qpos["quadrotor/root/"][0]
    assert first.first() and x == pytest.approx(float(first.observation["vehicle"][0]))
    assert env.metrics()["termination"] == ""


def test_landing_terminates_with_discount_zero_and_step_restarts():
    env = QuadrotorCoverageDmEnv(TaskConfig(map="pad", global_pool=2), seed=0, gmap=parse_map_text(PAD_MAP))
    env.reset()
    step = env.step(np.int64(Action.LAND))
    assert step.last() and step.discount == 0.0 and env.metrics()["landed"]
    assert env.step(np.int64(Action.HOVER)).first()


def test_truncation_keeps_discount_one():
    env = QuadrotorCoverageDmEnv(TaskConfig(map="pad", global_pool=2, max_steps=1), seed=0,
                                 gmap=parse_map_text(PAD_MAP))
    env.reset()
    step = env.step(np.int64(Action.HOVER))
    assert step.last() and step.discount == 1.0 and env.metrics()["termination"] == "max_steps"


def test_divergence_is_a_truncation_with_sound_observations():
    env = urban()
    env.reset()
    env.task.data.qvel[:] = np.nan
    step = env.step(np.int64(Action.EAST))
    assert step.step_type == dm_env.StepType.LAST and step.discount == 1.0
    assert env.metrics()["termination"] == "diverged"
    for key, value in step.observation.items():
        env.observation_spec()[key].validate(value)


def test_bad_actions_raise():
    env = urban()
    env.reset()
    with pytest.raises(ValueError, match="action"):
        env.step(np.float64("nan"))
    with pytest.raises(ValueError, match="action"):
        env.step(np.int64(9))


def test_the_adapter_is_exported_by_the_quadrotor_package():
    import hrgl_bench.envs.quadrotor as quadrotor

    assert quadrotor.QuadrotorCoverageDmEnv is QuadrotorCoverageDmEnv
    assert "QuadrotorCoverageDmEnv" in quadrotor.__all__


# --- control_substep: the flight in slices, for a viewer (issue 18) ------------------------------------------

SLICE = 0.25
MOVES = (Action.NORTH, Action.EAST, Action.HOVER, Action.WEST, Action.SOUTH, Action.LAND)


class SlicedEnvironmentTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return urban(control_substep=SLICE)

    def make_action_sequence(self):
        for _ in range(40):
            for action in MOVES:
                yield np.int64(action)


def _unsliced(actions):
    env = urban()
    steps = [env.reset()]
    for action in actions:
        steps.append(env.step(np.int64(action)))
        if steps[-1].last():
            break
    env.close()
    return steps


def test_slices_fly_each_action_in_pieces_and_score_it_once():
    env = urban(control_substep=SLICE)
    assert env.control_timestep() == SLICE
    env.reset()
    sliced, times, actions = [], [], iter(MOVES)
    action = next(actions)
    while True:
        before = float(env.physics.data.time)
        step = env.step(np.int64(action))
        times.append(float(env.physics.data.time) - before)
        if not env.action_in_flight:  # the action ended in this slice: its scored step
            sliced.append(step)
            if step.last():
                break
            action = next(actions)
    env.close()
    # Each slice flies SLICE of simulated time to within a control tick (20 ms; a slice ends at the first tick past
    # its time), the last of an action less; a cell move takes seconds, so most slices are whole ones.
    assert max(times) <= SLICE + 0.02 + 1e-9 and np.median(times) >= SLICE - 0.02 - 1e-9
    assert len(times) > 4 * len(sliced)
    # The scored steps are the unsliced env's, reward and observation alike.
    reference = _unsliced(MOVES)[1:]
    assert [s.step_type for s in sliced] == [s.step_type for s in reference]
    assert [s.reward for s in sliced] == pytest.approx([s.reward for s in reference])
    for a, b in zip(sliced, reference, strict=True):
        for key in a.observation:
            np.testing.assert_allclose(a.observation[key], b.observation[key], atol=1e-9)


def test_slices_in_between_score_nothing_and_repeat_the_last_observation():
    env = urban(control_substep=SLICE)
    first = env.reset()
    step = env.step(np.int64(Action.EAST))
    assert env.action_in_flight and step.mid() and step.reward == 0.0 and step.discount == 1.0
    for key in first.observation:
        np.testing.assert_array_equal(step.observation[key], first.observation[key])
    env.step(np.int64(Action.LAND))  # ignored: the move flies on
    assert env.action_in_flight
    env.reset()  # mid-flight: the action finishes unheld, and a new episode starts
    assert not env.action_in_flight and env.task.steps[0] == 0
    env.close()


@pytest.mark.parametrize("bad", [0, -0.1, float("nan"), True, "0.1"])
def test_a_bad_substep_is_named(bad):
    with pytest.raises(ValueError, match=f"control_substep must be a positive number of seconds \\(or None\\), "
                                         f"got {bad!r}"):
        QuadrotorCoverageDmEnv(task_config_for_map("urban"), control_substep=bad)


def test_the_sensor_footprint_is_the_square_of_cells_the_coverage_counts():
    env = urban()
    env.reset()
    task = env.task
    row, col = divmod(int(task.pos[0]), task.map.shape[1])
    x, y, half = task.sensor_footprint
    assert (x, y) == pytest.approx(task.frame.cell_to_xy(row, col))
    # At the flight altitude the camera sees the grid's (2r+1)^2 square, r = sensor_half_size.
    assert half == pytest.approx((task.config.sensor_half_size + 0.5) * task.frame.cell_size)
    env.close()
