"""The method registry: every entry builds its config and an agent that acts, and its facts are consistent."""

from __future__ import annotations

import numpy as np
import pytest

from hrgl_bench.agents.base import LearningAgent, Policy
from hrgl_bench.agents.factory import KINDS, build_agent, method_config
from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.agents.registry import (
    BASELINE_HIERARCHY,
    CEILINGS,
    COLOURS,
    DDQN,
    HIERARCHICAL,
    LABELS,
    LEARNED,
    METHOD_BASES,
    METHODS,
    REFERENCE_POLICIES,
)
from hrgl_bench.typed import ConfigError
from tests.agents.test_hierarchy import TINY_TASK, params_for, tiny_core


@pytest.mark.parametrize("name", METHOD_BASES)
def test_every_registered_method_builds_an_agent_that_acts(name):
    spec = METHODS[name]
    config = method_config(name, params_for(name), 0)
    assert (config is None) == (spec.kind == "reference")
    if config is not None:
        assert isinstance(config, KINDS[spec.kind].config)
    core = tiny_core(2)
    agent = build_agent(name, config, TINY_TASK, 0, core=core)
    assert agent.name == name and isinstance(agent, Policy)
    assert isinstance(agent, LearningAgent) == spec.learns
    obs = core.reset()
    agent.begin_episodes(core, np.arange(2))
    actions = agent.act(obs, core)
    assert actions.shape == (2,) and actions.dtype == np.int64
    assert ((actions >= 0) & (actions < core.num_actions)).all()


def test_the_registry_s_facts_are_consistent():
    assert METHOD_BASES == ("hrl", "achmp", "hrgl", "flat", "sb3", "greedy", "boustrophedon", "random")
    assert HIERARCHICAL == ("hrl", "achmp", "hrgl") and (*HIERARCHICAL, "flat", "sb3") == LEARNED
    assert (*HIERARCHICAL, "flat") == DDQN  # the methods the suites' [learner] table configures
    assert REFERENCE_POLICIES == ("greedy", "boustrophedon", "random")
    assert len(set(COLOURS.values())) == len(COLOURS) and len(set(LABELS.values())) == len(LABELS)
    assert all(m.description for m in METHODS.values())
    # What each hierarchical variant adds: ACHMP the adjacency loss, HRGL landmarks on top of it.
    assert [(METHODS[n].adjacency, METHODS[n].landmarks) for n in HIERARCHICAL] == [
        (False, False), (True, False), (True, True)]
    assert not any(m.adjacency or m.landmarks for m in METHODS.values() if m.kind != "hierarchical")
    assert {m.kind for m in METHODS.values() if m.learns} == set(KINDS)
    # The paper's baseline (HRL, neither addition) pretrains the shared low level; the classical planners, not the
    # random floor, make the tables' reference ceiling.
    assert BASELINE_HIERARCHY == "hrl" and CEILINGS == ("greedy", "boustrophedon")


def test_unknown_methods_and_reference_parameters_are_refused():
    with pytest.raises(ConfigError, match="unknown method 'nosuch'"):
        method_config("nosuch", {}, 0)
    with pytest.raises(ConfigError, match="the 'greedy' reference takes no parameters"):
        method_config("greedy", {"lr": 1.0}, 0)
    with pytest.raises(ValueError, match="unknown reference policy 'flat'"):
        make_reference_policy("flat")
