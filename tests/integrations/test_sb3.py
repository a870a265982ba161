"""The Stable-Baselines3 adapter: SB3's VecEnv behaviour (against SB3's own DummyVecEnv over single envs, and
against the core stepped by hand), its masks for sb3-contrib, the suite's task, its errors, and SB3's DQN and
MaskablePPO training through it on 64 envs with no other wrapper."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3", reason="the sb3 extra is not installed (pip install 'hrgl-bench[sb3]')")
pytest.importorskip("sb3_contrib", reason="the sb3 extra is not installed (pip install 'hrgl-bench[sb3]')")

from sb3_contrib import MaskablePPO  # noqa: E402
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported  # noqa: E402
from stable_baselines3 import DQN  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecMonitor  # noqa: E402

from hrgl_bench.envs.config import task_config_for_map  # noqa: E402
from hrgl_bench.envs.grid.core import GridCore  # noqa: E402
from hrgl_bench.envs.grid.env import GridCoverageEnv  # noqa: E402
from hrgl_bench.integrations.sb3 import GridCoverageSB3VecEnv  # noqa: E402
from hrgl_bench.runner.suites import UnknownNameError, load_suites, suite_task  # noqa: E402
from tests.helpers import error_without  # noqa: E402

# Short batteries and a step cap, so a few hundred steps end episodes by landing, crash and truncation alike.
SHORT = task_config_for_map("urban", battery_range=(5, 14), max_steps=10, action_mask="return")


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """One intra-op thread, as the project's own training runs use (hrgl_bench.compute): on a shared 2-core
    machine two threads made the small networks' updates several times slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _row(obs: dict, i: int) -> dict:
    return {key: value[i] for key, value in obs.items()}


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def _random_valid(rng: np.random.Generator, masks: np.ndarray) -> np.ndarray:
    """One allowed action per env, uniformly among the allowed ones."""
    return np.array([rng.choice(np.flatnonzero(row)) for row in masks])


# --- SB3's VecEnv behaviour -------------------------------------------------------------------------------

def test_the_adapter_steps_as_sb3s_dummy_vec_env_over_single_envs():
    n = 6
    ours = GridCoverageSB3VecEnv(n, SHORT)
    theirs = DummyVecEnv([lambda: GridCoverageEnv(SHORT) for _ in range(n)])
    ours.seed(5)
    theirs.seed(5)
    assert _same(ours.reset(), theirs.reset())
    rng = np.random.default_rng(0)
    endings = truncations = 0
    for _ in range(250):
        masks = np.stack(ours.env_method("action_masks"))
        assert np.array_equal(masks, np.stack(theirs.env_method("action_masks")))
        # Any action of the space, masked or not: the mask would fly every episode home before truncation.
        actions = rng.integers(0, ours.action_space.n, size=n)
        obs, reward, done, infos = ours.step(actions)
        e_obs, e_reward, e_done, e_infos = theirs.step(actions)
        assert _same(obs, e_obs)
        assert reward.dtype == np.float32 and np.allclose(reward, e_reward)
        assert np.array_equal(done, e_done)
        for i in np.flatnonzero(done):
            endings += 1
            truncations += infos[i]["TimeLimit.truncated"]
            assert _same(infos[i]["terminal_observation"], e_infos[i]["terminal_observation"])
            assert infos[i]["TimeLimit.truncated"] == e_infos[i]["TimeLimit.truncated"]
    assert endings > 100 and truncations > 5


def test_terminal_observation_is_the_finished_episodes_last_view_and_the_obs_the_next_first():
    """Against the core stepped by hand: step, observe (the last view), restart the finished, observe again."""
    n = 5
    env, core = GridCoverageSB3VecEnv(n, SHORT, seed=3), GridCore(SHORT, n, seed=3)
    first = env.reset()
    assert _same(first, core.reset())
    rng = np.random.default_rng(1)
    for _ in range(120):
        actions = rng.integers(0, env.action_space.n, size=n)
        obs, _, done, infos = env.step(actions)
        result = core.step(actions)
        last = {k: v.copy() for k, v in core.observe().items()}
        lengths, returns = core.steps.copy(), core.return_reward.copy()
        ended = result.terminated | result.truncated
        assert np.array_equal(done, ended)
        core.reset(np.flatnonzero(ended), observe=False)
        assert _same(obs, core.observe())
        for i in range(n):
            if ended[i]:
                assert _same(infos[i]["terminal_observation"], _row(last, i))
                assert infos[i]["episode"]["l"] == lengths[i]
                assert infos[i]["episode"]["r"] == pytest.approx(returns[i], abs=1e-6)
                assert infos[i]["TimeLimit.truncated"] == bool(result.truncated[i])
            else:
                assert infos[i] == {}
        assert np.array_equal(env.action_masks(), core.action_masks())


def test_episode_info_is_monitors_and_metrics_come_when_asked():
    env = GridCoverageSB3VecEnv(4, SHORT, seed=0, episode_metrics=True)
    monitored = VecMonitor(GridCoverageSB3VecEnv(4, SHORT, seed=0))
    env.reset()
    monitored.reset()
    rng = np.random.default_rng(2)
    seen = 0
    for _ in range(60):
        actions = rng.integers(0, env.action_space.n, size=4)
        _, _, done, infos = env.step(actions)
        _, _, m_done, m_infos = monitored.step(actions)
        assert np.array_equal(done, m_done)
        for i in np.flatnonzero(done):
            seen += 1
            ours, monitors = infos[i]["episode"], m_infos[i]["episode"]
            assert ours["l"] == monitors["l"] == infos[i]["steps"]
            assert ours["r"] == pytest.approx(monitors["r"], abs=1e-4)
            assert ours["r"] == pytest.approx(infos[i]["return"])
            assert 0.0 <= infos[i]["coverage"] <= 1.0 and infos[i]["cral"] == infos[i]["coverage"] * infos[i]["landed"]
            assert "coverage" not in m_infos[i]  # the metrics come only when asked for
    assert seen > 10


def test_reset_after_autoreset_and_seeding_follow_sb3():
    env = GridCoverageSB3VecEnv(3, SHORT)
    env.seed(11)
    first = env.reset()
    for i in range(3):
        single, _ = GridCoverageEnv(SHORT).reset(seed=11 + i)
        assert _same(_row(first, i), single)
    for _ in range(30):
        env.step(np.zeros(3, dtype=np.int64))
    env.seed(11)
    assert _same(env.reset(), first)  # reseeded: the same first episodes
    assert not _same(env.reset(), first)  # seeds are used once, as SB3's VecEnv.seed says


def test_masks_and_sb3_wrappers():
    env = GridCoverageSB3VecEnv(8, SHORT, seed=0)
    env.reset()
    assert is_masking_supported(env)
    masks = get_action_masks(env)
    assert masks.shape == (8, env.action_space.n) and masks.dtype == bool
    assert np.array_equal(masks, env.action_masks())
    assert [m.tolist() for m in env.env_method("action_masks", indices=[2, 5])] == masks[[2, 5]].tolist()
    wrapped = VecCheckNan(VecMonitor(env), raise_exception=True)
    assert np.array_equal(get_action_masks(wrapped), masks)
    for _ in range(20):
        wrapped.step(_random_valid(np.random.default_rng(0), get_action_masks(wrapped)))
    assert env.get_attr("render_mode") == [None] * 8 and env.env_is_wrapped(VecMonitor) == [False] * 8


# --- the suite's task -------------------------------------------------------------------------------------

def test_suite_task_is_exactly_the_task_the_runner_trains_on():
    suite = load_suites(["urban"])[0]
    env = GridCoverageSB3VecEnv(4, suite_task("urban"), seed=0)
    assert env.config == suite.task == suite.jobs("smoke", ["hrl"], seeds=1)[0].task
    assert env.config.action_mask == "return"  # every suite's rule, not TaskConfig's default "refused"
    generalisation = load_suites(["generalisation"])[0]
    assert suite_task("generalisation", 1) == generalisation.tasks_for(1)[0] != suite_task("generalisation", 0)
    with pytest.raises(UnknownNameError, match="unknown suite 'atlantis'"):
        suite_task("atlantis")
    with pytest.raises(ValueError, match="seed_index must be an integer >= 0, got -1"):
        suite_task("urban", -1)


def test_the_adapter_sits_below_the_runner():
    # The runner imports the agents, and the sb3 agent this adapter: importing the runner from here closed a circle.
    script = ("import sys, hrgl_bench.integrations.sb3\n"
              "print(any(m.startswith('hrgl_bench.runner') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "False"


# --- bad input ----------------------------------------------------------------------------------------------

def test_bad_input_gets_one_line_naming_the_value():
    env = GridCoverageSB3VecEnv(4, SHORT)
    with pytest.raises(RuntimeError, match="call reset first"):
        env.step(np.zeros(4, dtype=np.int64))
    env.reset()
    with pytest.raises(ValueError, match=r"expected a batch of 4 actions with shape \(4,\), got shape \(3,\)"):
        env.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match="action 9 is outside the action space Discrete"):
        env.step(np.array([0, 9, 0, 0]))
    with pytest.raises(AttributeError, match="no per-env method 'render'"):
        env.env_method("render")
    with pytest.raises(ValueError, match=r"env indices must lie in \[0, 4\), got \[7\]"):
        env.env_method("action_masks", indices=[7])
    with pytest.raises(ValueError, match="set for all of them or none"):
        env.set_attr("render_mode", None, indices=[0])
    env.set_options({"fast": True})
    with pytest.raises(ValueError, match="take no reset options, got {'fast': True}"):
        env.reset()
    for bad in (0, 2.0, True):
        with pytest.raises(ValueError, match=f"num_envs must be an integer >= 1, got {bad!r}"):
            GridCoverageSB3VecEnv(bad, SHORT)
    with pytest.raises(ValueError, match="episode_metrics must be True or False, got 'yes'"):
        GridCoverageSB3VecEnv(2, SHORT, episode_metrics="yes")


def test_importing_without_sb3_says_which_extra_to_install():
    assert error_without("stable_baselines3", "import hrgl_bench.integrations.sb3") == (
        "hrgl_bench.integrations.sb3: stable_baselines3 is not installed; it comes with the sb3 extra: "
        "pip install 'hrgl-bench[sb3]'")


# --- SB3's algorithms train through it ------------------------------------------------------------------

SMALL_NET = {"net_arch": [32]}


def test_dqn_trains_on_64_envs_through_the_adapter_alone():
    env = GridCoverageSB3VecEnv(64, suite_task("urban"))
    model = DQN("MultiInputPolicy", env, buffer_size=20_000, learning_starts=1_024, batch_size=32, train_freq=1,
                gradient_steps=1, target_update_interval=500, policy_kwargs=SMALL_NET, seed=0, device="cpu")
    assert model.get_env() is env  # no wrapper added
    model.learn(total_timesteps=64 * 300)
    assert model.num_timesteps == 64 * 300 and model._n_updates > 200
    assert len(model.ep_info_buffer) > 0  # SB3 logged episodes from the adapter's "episode" infos
    assert model.replay_buffer.size() > 0


def test_maskable_ppo_trains_on_64_envs_through_the_adapter_alone():
    env = GridCoverageSB3VecEnv(64, suite_task("urban"))
    model = MaskablePPO("MultiInputPolicy", env, n_steps=32, batch_size=512, n_epochs=2, policy_kwargs=SMALL_NET,
                        seed=0, device="cpu")
    assert model.get_env() is env
    model.learn(total_timesteps=64 * 32 * 4)
    assert model.num_timesteps == 64 * 32 * 4 and model._n_updates == 8
    assert len(model.ep_info_buffer) > 0
    # Every action of the last rollout was one its mask allowed.
    buffer = model.rollout_buffer
    actions = buffer.actions.reshape(-1).astype(int)
    masks = buffer.action_masks.reshape(len(actions), -1).astype(bool)
    assert masks[np.arange(len(actions)), actions].all()


def test_the_readmes_snippet_runs_as_printed(capsys):
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    section = readme[readme.index("### Stable-Baselines3"):]
    snippet = section.split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(snippet, "README.md (Stable-Baselines3)", "exec"), {})
    printed = capsys.readouterr().out
    assert printed.startswith("{'r': ") and "'l': " in printed


def test_observation_buffers_are_reused_only_once_no_one_holds_them():
    env, core = GridCoverageSB3VecEnv(4, SHORT, seed=0), GridCore(SHORT, 4, seed=0)
    held = [env.reset()]
    core.reset()
    rng = np.random.default_rng(3)
    pooled = 0
    for step in range(40):
        actions = rng.integers(0, env.action_space.n, size=4)
        obs, _, done, _ = env.step(actions)
        pooled += any(obs["global"] is kept["global"] for kept in env._buffers._sets)
        result = core.step(actions)
        core.reset(np.flatnonzero(result.terminated | result.truncated), observe=False)
        expected = core.observe()
        assert _same(obs, expected)
        # No array handed out is one still held, even by a view of one row.
        assert not any(np.shares_memory(obs[k], h[k]) for h in held for k in obs)
        obs["global"][:] = -1.0  # a holder scribbles over its arrays, then lets them go
        if step % 5 == 0:
            held.append({"local": obs["local"][0], "global": obs["global"], "battery": obs["battery"],
                         "position": obs["position"]})
        elif len(held) > 3:
            held.pop(0)
    assert len(env._buffers._sets) <= env._buffers.KEEP
    # Most steps reused a kept set let go of; while all were held, fresh sets were made (and not kept).
    assert 20 < pooled < 40
