"""The one step loop (hrgl_bench/rollout.py) against episodes worked out by hand on a two-row strip.

The strip: the pad at (0, 0), three targets east of it, a free row below. The camera sees only its own cell
(``sensor_half_size=0``), the battery is always 10, every episode starts on the pad. Two scripted pilots:

- *tour*: east three times (covering a target each), west three times back to the pad, west once more (off the
  map: refused), then land. 8 steps; return 3 x (0.4 - 0.2) + 3 x (-0.2) + (-1.0 - 0.2) + 0 = -1.2; coverage
  1/3 after step 1 and 2/3 after step 2, so the milestones 0.3 and 0.9 are reached at steps 1 and 3.
- *hover*: hovers on the pad until the battery is empty. 10 steps, nothing covered, a crash:
  return 10 x (-0.2) - 150 = -152.
"""

import numpy as np
import pytest

from hrgl_bench.envs.config import Action, TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.experiment.evaluate import run_episodes
from hrgl_bench.maps.loader import parse_map_text
from hrgl_bench.rollout import Began, Stepped, rollout, split_episodes

STRIP = "LTTT\n....\n"
TASK = TaskConfig(map="strip", battery_range=(10, 10), sensor_half_size=0, local_size=3, global_pool=1,
                  milestones=(0.3, 0.9), start_cell=(0, 0))
E, W, HOVER, LAND = Action.EAST, Action.WEST, Action.HOVER, Action.LAND
TOUR = [E, E, E, W, W, W, W, LAND]
HOVER_TEN = [HOVER] * 10


class Scripted:
    """Plays each env's script from its start at every new episode."""

    name = "scripted"

    def __init__(self, scripts: list[list[Action]]):
        self.scripts = scripts
        self.at = np.zeros(len(scripts), dtype=np.int64)
        self.begun: list[list[int]] = []

    def begin_episodes(self, state, envs) -> None:
        self.at[envs] = 0
        self.begun.append(np.asarray(envs).tolist())

    def act(self, obs, state, explore: bool = False) -> np.ndarray:
        actions = np.array([int(s[min(k, len(s) - 1)]) for s, k in zip(self.scripts, self.at, strict=True)])
        self.at += 1
        return actions


def strip_core(n: int = 2) -> GridCore:
    return GridCore(TASK, n, seed=0, gmap=parse_map_text(STRIP))


def test_split_episodes_gives_the_first_envs_one_more():
    assert split_episodes(7, 3).tolist() == [3, 2, 2]
    assert split_episodes(2, 4).tolist() == [1, 1, 0, 0]
    with pytest.raises(ValueError, match="episodes must be >= 1"):
        split_episodes(0, 2)


def test_a_quota_of_episodes_plays_each_env_its_share_then_idles_it():
    core = strip_core()
    policy = Scripted([TOUR, HOVER_TEN])
    events = list(rollout(policy, core, np.array([2, 1])))
    began = [e.envs.tolist() for e in events if isinstance(e, Began)]
    steps = [e for e in events if isinstance(e, Stepped)]
    assert began == [[0, 1], [0]] == policy.begun  # env 0 restarts after its tour, env 1 never
    assert len(steps) == 16  # env 0: two tours of 8 steps; env 1's 10 hovers fit inside them
    assert [e.finished.tolist() for e in steps if len(e.finished)] == [[0], [1], [0]]
    assert [i + 1 for i, e in enumerate(steps) if len(e.finished)] == [8, 10, 16]
    assert steps[9].running.tolist() == [True, True] and steps[10].running.tolist() == [True, False]
    assert core.steps[1] == 10 and core.crashed[1] and core.done[1]  # the idle env kept its final state


def test_run_episodes_records_the_hand_worked_metrics_and_paths():
    log = run_episodes(Scripted([TOUR, HOVER_TEN]), strip_core(), 3, record_trajectories=True)
    tour = {"env": 0.0, "coverage": 1.0, "landed": 1.0, "crashed": 0.0, "cral": 1.0, "steps": 8.0, "battery": 2.0,
            "safety_activations": 1.0, "return": -1.2, "start_row": 0.0, "start_col": 0.0, "start_battery": 10.0,
            "steps_to_0.30": 1.0, "steps_to_0.90": 3.0}
    hover = {"env": 1.0, "coverage": 0.0, "landed": 0.0, "crashed": 1.0, "cral": 0.0, "steps": 10.0, "battery": 0.0,
             "safety_activations": 0.0, "return": -152.0, "start_row": 0.0, "start_col": 0.0, "start_battery": 10.0,
             "steps_to_0.30": -1.0, "steps_to_0.90": -1.0}
    assert log.records == [pytest.approx(tour), pytest.approx(hover), pytest.approx(tour)]  # completion order
    path = [(0, 0), (0, 1), (0, 2), (0, 3), (0, 2), (0, 1), (0, 0), (0, 0), (0, 0)]
    assert log.trajectories == [path, [(0, 0)] * 11, path]


def test_without_a_quota_every_finished_episode_restarts():
    core = strip_core(1)
    events = rollout(Scripted([TOUR]), core)
    seen = [next(events) for _ in range(1 + 8 + 1 + 8)]
    assert [type(e).__name__ for e in seen] == ["Began"] + ["Stepped"] * 8 + ["Began"] + ["Stepped"] * 8
    assert [len(e.finished) for e in seen if isinstance(e, Stepped)] == [0] * 7 + [1] + [0] * 7 + [1]
    events.close()


def test_copy_obs_keeps_the_observation_each_action_was_chosen_on():
    after: list[dict[str, np.ndarray]] = []  # a snapshot of each step's next observation
    chosen_on: list[dict[str, np.ndarray]] = []
    for event in rollout(Scripted([TOUR]), strip_core(1), np.array([1]), copy_obs=True):
        if isinstance(event, Stepped):
            assert event.obs is not event.next_obs
            chosen_on.append(event.obs)
            after.append({key: value.copy() for key, value in event.next_obs.items()})
    assert len(after) == 8
    for previous, obs in zip(after[:-1], chosen_on[1:], strict=True):  # step k+1 was chosen on what k left
        for key in obs:
            np.testing.assert_array_equal(obs[key], previous[key])
    assert not all(np.array_equal(chosen_on[0][k], chosen_on[1][k]) for k in chosen_on[0])  # they do change
    live = [e for e in rollout(Scripted([TOUR]), strip_core(1), np.array([1])) if isinstance(e, Stepped)]
    assert live[0].obs is live[0].next_obs  # without the copy both name the task's live buffers


def test_a_quota_for_another_number_of_envs_is_refused():
    with pytest.raises(ValueError, match="names 3 envs, the task has 2"):
        next(rollout(Scripted([TOUR, TOUR]), strip_core(), np.array([1, 1, 1])))
