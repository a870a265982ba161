"""The hierarchy's mechanisms against values worked out by hand on hand-made maps: HRGL's pseudo-landmark and
the random-subgoal prefill (issue 21: a mechanism broken on purpose must fail a test)."""

from __future__ import annotations

import numpy as np
import pytest

from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.maps.loader import parse_map_text

OPEN = """\
L.....
......
......
......
T.....
"""
OPEN_TASK = TaskConfig(map="open", battery_range=(40, 40), local_size=5, global_pool=1, action_mask="return")


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/agents/conftest.py


def agent_on_open(method: str, **params):
    core = GridCore(OPEN_TASK, 1, seed=0, gmap=parse_map_text(OPEN))
    agent = build_agent(method, method_config(method, params, seed=0), OPEN_TASK, 0, core)
    return agent, core


def test_hrgl_pseudo_landmark_steps_two_blocks_from_the_uav_toward_the_dynamic_goal_by_hand():
    # Landmarks off: the plan is [UAV, goal], so the pseudo-landmark lies delta = pseudo_step * g = 2 cells from
    # the UAV's cell (0, 0) toward the goal. The only uncovered targets are in block (4, 0) (g = 1): the goal.
    # By hand: (0, 0) + 2 * (4, 0) / 4 = (2, 0), over the map's (H - 1, W - 1) = (4, 5): (0.5, 0.0).
    agent, core = agent_on_open("hrgl", landmarks={"use_coverage": False, "use_target": False})
    agent._psi_ready = lambda: True  # an untrained psi: with two nodes the plan does not depend on it
    core.reset()
    gh, gw = agent.subgoals.global_shape
    channels = core.observe()["global"].shape[1]
    targets = np.zeros((1, channels, gh, gw), dtype=np.float32)
    targets[0, 3, 4, 0] = 1.0
    pseudo = agent._pseudo_landmarks(np.array([0]), np.array([0]), {"global": targets}, core,
                                     agent.option_state(core))
    np.testing.assert_allclose(pseudo, [[0.5, 0.0]], atol=1e-6)
    # From (4, 5) the goal (4, 0) is 5 cells west: (4, 3), i.e. (1.0, 0.6).
    pseudo = agent._pseudo_landmarks(np.array([0]), np.array([4 * 6 + 5]), {"global": targets}, core,
                                     agent.option_state(core))
    np.testing.assert_allclose(pseudo, [[1.0, 0.6]], atol=1e-6)


def test_the_prefill_picks_at_random_and_then_hands_over_to_the_high_level():
    agent, core = agent_on_open("hrl", random_subgoal_steps=50)
    asked = []
    real_act = agent.high.act
    agent.high.act = lambda *args, **kwargs: asked.append(1) or real_act(*args, **kwargs)
    obs = core.reset()
    agent.begin_episodes(core, np.arange(1))
    agent.act(obs, core, explore=True)
    assert asked == []  # inside the prefill the high level is not asked
    agent._planned_env_steps = 50  # the prefill's 50 env steps are spent
    agent.option_state(core).needs_decision[0] = True
    agent.act(obs, core, explore=True)
    assert asked == [1]
    agent.option_state(core).needs_decision[0] = True
    agent._planned_env_steps = 0
    agent.act(obs, core, explore=False)  # greedy acting (evaluation) never uses the prefill
    assert asked == [1, 1]
