"""The runner's ``sb3`` method (MaskablePPO through the SB3 adapter): it faces exactly the suite's task, trains
for exactly the job's budget with the learning curve at the shared points, is seeded like every job, its
checkpoint reloads to the same policy, and its parameters are checked by key."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("sb3_contrib", reason="the sb3 extra is not installed (pip install 'hrgl-bench[sb3]')")

from hrgl_bench.agents.factory import method_config  # noqa: E402
from hrgl_bench.agents.sb3 import MaskablePPOAgent, SB3Config  # noqa: E402
from hrgl_bench.envs.config import task_config_for_map  # noqa: E402
from hrgl_bench.envs.grid.core import GridCore  # noqa: E402
from hrgl_bench.experiment.budget import TrainConfig  # noqa: E402
from hrgl_bench.experiment.evaluate import run_episodes, summarise  # noqa: E402
from hrgl_bench.experiment.job import JobSpec, load_agent, run_job  # noqa: E402
from hrgl_bench.runner.suites import load_suites  # noqa: E402
from hrgl_bench.seeding import stream  # noqa: E402
from hrgl_bench.typed import ConfigError
from tests.helpers import error_without  # noqa: E402

SHORT = task_config_for_map("urban", battery_range=(8, 14), max_steps=14, action_mask="return")
TINY = {"n_steps": 16, "batch_size": 32, "n_epochs": 2, "hidden_sizes": [16]}
# 4 envs x 16 steps = 64 per rollout: 200 is no multiple of it, so the budget's stop lands inside a rollout.
BUDGET = TrainConfig(total_env_steps=200, num_envs=4, eval_every=100, eval_episodes=2, eval_envs=2)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _spec(seed: int = 0, **params) -> JobSpec:
    return JobSpec("s", "sb3", "sb3", seed, SHORT, params={**TINY, **params}, train=BUDGET, final_episodes=4)


@pytest.mark.parametrize("suite", ["urban", "mahan", "generalisation"])
def test_every_main_suite_runs_sb3_on_its_own_task_with_the_same_configuration(suite):
    loaded = load_suites([suite])[0]
    specs = list(loaded.jobs("quick", ["sb3", "flat"], 1))
    sb3, flat = (next(s for s in specs if s.method == m) for m in ("sb3", "flat"))
    assert sb3.task == flat.task and sb3.task.action_mask == "return"  # exactly the suite's task, masks included
    assert sb3.train == flat.train  # the profile's budget, as every learned method's
    assert sb3.params == {}  # one configuration: SB3Config's defaults, the same in every suite
    assert method_config("sb3", sb3.params, seed=3) == SB3Config(seed=3)


def test_a_job_trains_for_exactly_its_budget_with_the_shared_curve_points(tmp_path):
    path = tmp_path / "s" / "sb3" / "seed0" / "checkpoint.pt"
    outcome = run_job(_spec(), path)
    assert outcome.env_steps == BUDGET.total_env_steps  # stopped inside the fourth rollout, not after it
    assert [p.env_steps for p in outcome.curve] == [0, 100, 200]
    # Three full rollouts trained (the fourth, cut short, is not): 2 epochs of 64 / 32 = 2 minibatches each.
    assert outcome.gradient_updates == 3 * 2 * 2
    assert 0.0 <= outcome.final["coverage"] <= 1.0 and len(outcome.episodes) == 4
    # The checkpoint reloads to the same greedy policy: its final episodes again give the job's final metrics.
    reloaded, payload = load_agent(path, SHORT)
    assert payload["base"] == "sb3" and reloaded.env_steps == 200 and reloaded.gradient_updates == 12
    core = GridCore(SHORT, 4, seed=stream(0, "final-eval"))
    log = run_episodes(reloaded, core, 4)
    assert summarise(log, SHORT.milestones, SHORT.max_episode_steps) == outcome.final


def test_a_job_is_a_function_of_its_seed():
    first, again, other = (run_job(_spec(seed)) for seed in (0, 0, 1))
    assert first.episodes == again.episodes and first.curve[-1].metrics == again.curve[-1].metrics
    assert first.episodes != other.episodes


def test_actions_are_the_tasks_allowed_ones_greedy_or_sampled():
    agent = MaskablePPOAgent(SHORT, SB3Config(**TINY))
    core = GridCore(SHORT, 16, seed=2)
    obs = core.reset()
    for step in range(30):
        masks = core.action_masks()
        actions = agent.act(obs, core, explore=step % 2 == 0)
        assert actions.shape == (16,) and actions.dtype == np.int64
        assert masks[np.arange(16), actions].all()
        core.step(actions)
        if core.done.any():
            core.reset(np.flatnonzero(core.done), observe=False)
        obs = core.observe()


def test_it_acts_on_an_observation_with_keys_it_was_not_built_for():
    # The MuJoCo task's observation adds `vehicle` (the transfer flies grid-trained agents unchanged).
    agent = MaskablePPOAgent(SHORT, SB3Config(**TINY))
    core = GridCore(SHORT, 4, seed=2)
    obs = core.reset()
    with_vehicle = {**obs, "vehicle": np.zeros((4, 13), dtype=np.float32)}
    np.testing.assert_array_equal(agent.act(with_vehicle, core), agent.act(obs, core))


@pytest.mark.parametrize(("params", "key", "words"), [
    ({"n_steps": 0}, "methods.sb3.n_steps", "n_steps must be >= 1, got 0"),
    ({"gamma": 1.5}, "methods.sb3.gamma", "gamma must lie in (0, 1], got 1.5"),
    ({"hidden_sizes": []}, "methods.sb3.hidden_sizes", "hidden_sizes must be one or more positive sizes"),
    ({"lr": 1e-4}, "methods.sb3.lr", "unknown key"),
])
def test_bad_parameters_get_one_line_naming_the_key(params, key, words):
    with pytest.raises(ConfigError) as info:
        method_config("sb3", params, seed=0, prefix="methods.sb3")
    message = str(info.value)
    assert words in message and "\n" not in message
    assert message.startswith("methods.sb3")


def test_without_the_extra_building_the_agent_says_which_to_install():
    message = error_without("sb3_contrib", """
from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.envs.config import task_config_for_map
build_agent('sb3', method_config('sb3', {}, 0), task_config_for_map('urban'), 0)""")
    assert message == ("the sb3 method and the SB3 VecEnv adapter: sb3_contrib is not installed; it comes with the "
                       "sb3 extra: pip install 'hrgl-bench[sb3]'")


def test_attach_refuses_a_trained_agent():
    agent = MaskablePPOAgent(SHORT, SB3Config(**TINY))
    agent.model.num_timesteps = 64
    with pytest.raises(RuntimeError, match="this agent has trained already"):
        agent.attach(agent.model.get_env())
