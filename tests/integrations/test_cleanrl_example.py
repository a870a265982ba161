"""The CleanRL-style example (examples/cleanrl_dqn.py) runs as printed at a tiny budget, on the batched vector env
with the suites' masks, and its masked choices and real next observations are what it says."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "cleanrl_dqn.py"


def _example():
    spec = importlib.util.spec_from_file_location("cleanrl_dqn_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is made
    spec.loader.exec_module(module)
    return module


def test_the_example_runs_as_a_user_runs_it_on_64_envs():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # 64 envs, as the goal asks: 10 vector steps, gradient steps from the third on.
    out = subprocess.run([sys.executable, str(EXAMPLE), "--total-timesteps", "640", "--learning-starts", "128",
                          "--eval-episodes", "3", "--num-envs", "64"], capture_output=True, text=True, timeout=300,
                         env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    line = out.stdout.strip().splitlines()[-1]
    match = re.fullmatch(r"hrgl_bench/GridCoverage-Urban-v0: 640 env steps in \d+ s; greedy over 3 episodes: "
                         r"coverage (\d+\.\d)%, landed (\d+)%", line)
    assert match, line
    assert 0.0 <= float(match.group(1)) <= 100.0


def test_it_trains_on_the_batched_vector_env_with_the_suites_masks():
    example = _example()
    args = example.Args(total_timesteps=160, learning_starts=40, num_envs=4, eval_episodes=2)
    envs = example.make_envs(args, args.num_envs)
    assert type(envs.unwrapped).__name__ == "GridCoverageVectorEnv"  # the core itself, no SyncVectorEnv
    assert envs.unwrapped.config.action_mask == "return" and envs.metadata["autoreset_mode"].value == "SameStep"
    result = example.main(args)
    assert result["env_steps"] == 160 and 0.0 <= result["coverage"] <= 1.0 and 0.0 <= result["landed"] <= 1.0


def test_masked_choices_and_real_next_observations():
    example = _example()
    q = torch.tensor([[5.0, 1.0, 0.0], [0.0, 1.0, 9.0]])
    mask = torch.tensor([[False, True, True], [True, True, False]])
    assert example.masked_argmax(q, mask).tolist() == [1, 1]  # the best allowed action, never a masked one
    flat = np.zeros((2, 4), np.float32)
    next_mask = np.ones((2, 3), bool)
    final_obs = np.array([None, {"local": np.ones((1,)), "global": np.ones((1,)), "battery": np.ones(1),
                                 "position": np.ones(1)}], dtype=object)
    infos = {"_final_obs": np.array([False, True]), "final_obs": final_obs,
             "final_info": {"action_mask": np.array([[True, True, True], [False, False, True]])}}
    real_obs, real_mask = example.real_next(flat, next_mask, infos)
    assert real_obs[0].tolist() == [0, 0, 0, 0] and real_obs[1].tolist() == [1, 1, 1, 1]
    assert real_mask.tolist() == [[True, True, True], [False, False, True]]
    assert flat.sum() == 0  # the next observations themselves are left as they were
