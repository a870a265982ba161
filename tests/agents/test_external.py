"""External methods: a class outside the package loads, is checked against the protocol and builds through the one
registry; every kind of bad class is refused in one line naming it; a suite file can name one with params."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hrgl_bench.agents import external
from hrgl_bench.agents.external import (
    ExternalMethodError,
    canonical_target,
    load_external,
    method_spec,
    parse_method_option,
)
from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.agents.registry import EXTERNAL, METHODS, UnknownMethodError, registered_spec
from hrgl_bench.runner.suites import SuiteError, load_suite
from hrgl_bench.typed import ConfigError
from tests.agents.test_hierarchy import TINY_TASK, tiny_core

ROOT = Path(__file__).resolve().parents[2]
WALKER = f"{ROOT}/examples/nearest_target.py:NearestTarget"
LINEAR = f"{ROOT}/examples/linear_q.py:LinearQ"

GOOD = """
import numpy as np

class Scripted:
    '''Always the first allowed action.'''
    def __init__(self, context):
        self.context = context
    def begin_episodes(self, state, envs):
        pass
    def act(self, obs, state, explore=False):
        return state.action_masks().argmax(axis=1).astype(np.int64)
"""

BAD = {
    "no_act.py:NoAct": "class NoAct:\n    def begin_episodes(self, state, envs): pass\n",
    "half.py:Half": ("class Half:\n    def begin_episodes(self, s, e): pass\n"
                     "    def act(self, o, s, explore=False): pass\n"
                     "    def observe(self, *a): pass\n    def update(self): pass\n"),
    "bad_config.py:C": ("class C:\n    Config = dict\n    def begin_episodes(self, s, e): pass\n"
                        "    def act(self, o, s, explore=False): pass\n    def observe(self, *a): pass\n"
                        "    def update(self): pass\n    def state_dict(self): return {}\n"
                        "    def load_state_dict(self, s): pass\n    env_steps = gradient_updates = 0\n"),
    "raises.py:X": "raise RuntimeError('broken at import')\n",
    "syntax.py:X": "class X(\n",
    "func.py:f": "def f():\n    pass\n",
}
REASONS = {
    "no_act.py:NoAct": "class NoAct has no act method: a policy implements begin_episodes(state, envs) and act",
    "half.py:Half": "so it learns, but no state_dict, load_state_dict, env_steps, gradient_updates",
    "bad_config.py:C": "C.Config must be a dataclass",
    "raises.py:X": "RuntimeError: broken at import (",
    "syntax.py:X": "SyntaxError",
    "func.py:f": "'f' in",
}


@pytest.fixture
def folder(tmp_path) -> Path:
    (tmp_path / "good.py").write_text(GOOD)
    for target, text in BAD.items():
        (tmp_path / target.split(":")[0]).write_text(text)
    return tmp_path


def test_the_example_classes_load_check_register_and_act_through_the_factory():
    for target, learns, label in ((WALKER, False, "Nearest target (example)"), (LINEAR, True, "Linear Q (example)")):
        spec = method_spec(target)
        assert spec is EXTERNAL[target] and registered_spec(target) is spec
        assert (spec.kind, spec.learns, spec.label, spec.target) == ("external", learns, label, target)
        assert spec.colour not in {m.colour for m in METHODS.values()}
        core = tiny_core(2)
        agent = build_agent(target, method_config(target, {}, 0), TINY_TASK, 0, core=core)
        obs = core.reset()
        agent.begin_episodes(core, np.arange(2))
        actions = agent.act(obs, core)
        assert actions.shape == (2,) and actions.dtype == np.int64
        assert core.action_masks()[np.arange(2), actions].all()  # both examples pick allowed actions only
    assert external.suggested_name(WALKER) == "nearest-target" and external.suggested_name(LINEAR) == "linear-q"


def test_a_config_dataclass_takes_the_params_key_by_key():
    config = method_config(LINEAR, {"lr": 0.5}, 0)
    assert config.lr == 0.5 and config.gamma == 0.95
    valid = r"\(valid keys: epsilon, gamma, lr, optimism\)"
    with pytest.raises(ConfigError, match=r"methods\.mine\.nosuch: unknown key " + valid):
        method_config(LINEAR, {"nosuch": 1}, 0, prefix="methods.mine")
    with pytest.raises(ConfigError, match="takes no parameters"):
        method_config(WALKER, {"lr": 1}, 0)


def test_a_learner_checkpoint_round_trips(tmp_path):
    from hrgl_bench.checkpoint import read_checkpoint, write_checkpoint

    agent = build_agent(LINEAR, method_config(LINEAR, {}, 0), TINY_TASK, 0, core=tiny_core(2))
    agent.weights[:] = np.arange(agent.weights.size).reshape(agent.weights.shape)
    write_checkpoint(tmp_path / "c.pt", "agent", {"state": agent.state_dict()})
    other = build_agent(LINEAR, method_config(LINEAR, {}, 0), TINY_TASK, 1, core=tiny_core(2))
    other.load_state_dict(read_checkpoint(tmp_path / "c.pt", "agent")["state"])
    assert np.array_equal(other.weights, agent.weights)


def test_a_class_of_a_file_and_of_a_module_load(folder, monkeypatch):
    target = f"{folder}/good.py:Scripted"
    assert load_external(target).learns is False
    assert external.class_of(target).__module__.startswith("hrgl_bench_external.good_")
    monkeypatch.syspath_prepend(str(folder))
    assert load_external("good:Scripted").target == "good:Scripted"


def test_every_bad_class_is_refused_in_one_line_naming_it(folder):
    for target, reason in REASONS.items():
        with pytest.raises(ExternalMethodError) as caught:
            load_external(f"{folder}/{target}")
        message = str(caught.value)
        assert "\n" not in message and reason in message and str(folder) in message, message
        assert f"{folder}/{target}" not in EXTERNAL
    cases = {"nosuch_module_xyz:Cls": "no module named 'nosuch_module_xyz'",
             f"{folder}/missing.py:X": f"no such file {folder}/missing.py",
             f"{folder}/good.py:Nosuch": "has no 'Nosuch' (its classes: Scripted)",
             f"{folder}/good.py:": "expected FILE.py:CLASS or MODULE:CLASS"}
    for target, reason in cases.items():
        with pytest.raises(ExternalMethodError) as caught:
            load_external(target)
        assert reason in str(caught.value), str(caught.value)
    with pytest.raises(UnknownMethodError, match=r"unknown method 'nosuch' \(valid: hrl, .*FILE.py:CLASS"):
        method_spec("nosuch")


def test_method_options_and_targets():
    assert parse_method_option("a.py:X") == external.MethodOption(None, "a.py:X")
    assert parse_method_option("mine=pkg.mod:X") == external.MethodOption("mine", "pkg.mod:X")
    with pytest.raises(ExternalMethodError, match="may use letters"):
        parse_method_option("my method=a.py:X")
    assert canonical_target("pkg.mod:X") == "pkg.mod:X"
    assert canonical_target("examples/a.py:X", Path("/somewhere")) == "/somewhere/examples/a.py:X"


def test_an_entry_point_names_a_method(tmp_path, monkeypatch):
    # What `pip install` of a package declaring [project.entry-points."hrgl_bench.methods"] leaves on sys.path.
    (tmp_path / "ep_agent.py").write_text(GOOD)
    info = tmp_path / "ep_agent-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-agent\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[hrgl_bench.methods]\nep-mine = ep_agent:Scripted\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert external.entry_points()["ep-mine"] == "ep_agent:Scripted"
    spec = method_spec("ep-mine")
    assert (spec.name, spec.target, spec.kind) == ("ep-mine", "ep_agent:Scripted", "external")
    EXTERNAL.pop("ep-mine")
    sys.modules.pop("ep_agent", None)


def test_a_suite_file_names_an_external_method_relative_to_itself(tmp_path):
    suite = tmp_path / "mine.toml"
    body = textwrap.dedent("""
        [suite]
        description = "Urban with my method"
        map = "urban"
        [env]
        max_steps = 100
        [methods.greedy]
        [methods.mine]
        base = "{base}"
        params = {params}
    """)
    (tmp_path / "_shared.toml").write_text((ROOT / "suites" / "_shared.toml").read_text())
    (tmp_path / "agents").mkdir()
    (tmp_path / "agents" / "linear_q.py").write_text((ROOT / "examples" / "linear_q.py").read_text())
    suite.write_text(body.format(base="agents/linear_q.py:LinearQ", params="{ lr = 0.5 }"))
    copied = f"{(tmp_path / 'agents' / 'linear_q.py').resolve()}:LinearQ"
    loaded = load_suite(suite)
    entry = loaded.methods["mine"]
    assert (entry.base, entry.role, entry.label) == (copied, "external", "Linear Q (example)")
    assert loaded.method_params("mine", "smoke") == {"lr": 0.5}
    assert loaded.metadata()["methods"][1]["colour"] == method_spec(copied).colour
    suite.write_text(body.format(base="agents/linear_q.py:LinearQ", params="{ lr = 'fast' }"))
    with pytest.raises(SuiteError, match=r"mine.toml:\d+: methods\.mine\.params\.lr: "):
        load_suite(suite)
    suite.write_text(body.format(base="nowhere.py:X", params="{}"))
    with pytest.raises(SuiteError, match=r"mine.toml:\d+: methods\.mine\.base: 'nowhere.py:X': no such file"):
        load_suite(suite)
