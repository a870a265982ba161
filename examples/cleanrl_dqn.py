"""A CleanRL-style single-file DQN on the batched grid env: gymnasium's vector API, no wrapper, no hrgl-bench
agent code. Copy it, change it, run it.

    .venv/bin/python examples/cleanrl_dqn.py --total-timesteps 20000 --seed 0

It follows CleanRL's ``dqn.py`` (one file, a dataclass of arguments, a replay buffer, epsilon-greedy, a target
network), with what this task needs on top:

* the suite's task: ``action_mask="return"`` as every suite sets it (``gym.make``'s default masks only refused
  moves, which leaves "land on step 1" and running out of battery open);
* masked actions: the greedy action and the double-DQN target take the best *allowed* action, read from
  ``info["action_mask"]`` (and, for an episode that ended, ``info["final_info"]["action_mask"]``);
* the same-step autoreset (``autoreset_mode="SameStep"``): a finished env's last observation is
  ``info["final_obs"]``, so the stored transition is the real one, as CleanRL's ``real_next_obs``;
* optimistic initial Q-values (the output bias starts at ``q_init``): from zero, LAND (reward 0, the episode over)
  looks better than any move (-0.2 a step) before a flight has been tried, and epsilon-greedy alone lands at once.

What it reaches on Urban (18x18) with the defaults (20,000 env steps, 8 envs), greedy over 50 episodes: coverage
59.7%, 72.6% and 64.0% for seeds 0, 1 and 2, landed in every episode; 72-106 s each on a 2-core AMD EPYC (AVX2)
shared with other jobs. The random policy covers 4.7%. The tests run it at a tiny budget
(``tests/integrations/test_cleanrl_example.py``).
"""

from __future__ import annotations

# hrgl_bench before numpy and torch: importing it registers the hrgl_bench/ ids and pins the CPU kernels that
# numpy and torch choose at their own import (hrgl_bench/cpu_kernels.py), so the run repeats on other CPUs.
# isort: off
import hrgl_bench  # noqa: F401
# isort: on

import argparse
import random
import time
from dataclasses import dataclass, fields

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

KEYS = ("local", "global", "battery", "position")


@dataclass
class Args:
    env_id: str = "hrgl_bench/GridCoverage-Urban-v0"
    seed: int = 0
    num_envs: int = 8
    total_timesteps: int = 20_000
    """env steps over all envs"""
    learning_rate: float = 1e-4
    buffer_size: int = 50_000
    gamma: float = 0.95
    tau: float = 0.005
    """soft target-network update per gradient step"""
    batch_size: int = 64
    start_e: float = 1.0
    end_e: float = 0.05
    exploration_fraction: float = 0.3
    learning_starts: int = 1_000
    train_frequency: int = 1
    """vector steps between gradient steps"""
    q_init: float = 2.0
    eval_episodes: int = 50
    threads: int = 1


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in fields(Args):
        parser.add_argument(f"--{f.name.replace('_', '-')}", type=type(f.default), default=f.default)
    return Args(**vars(parser.parse_args()))


def make_envs(args: Args, num_envs: int):
    # The batched core behind gymnasium's vector API: one numpy step for all envs, no SyncVectorEnv needed.
    return gym.make_vec(args.env_id, num_envs=num_envs, action_mask="return", autoreset_mode="SameStep")


def flatten(obs: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([obs[k].reshape(len(obs[k]), -1).astype(np.float32) for k in KEYS], axis=1)


class QNetwork(nn.Module):
    def __init__(self, n_inputs: int, n_actions: int, q_init: float):
        super().__init__()
        self.network = nn.Sequential(nn.Linear(n_inputs, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(),
                                     nn.Linear(256, n_actions))
        nn.init.constant_(self.network[-1].bias, q_init)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.network(x)


def masked_argmax(q: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    return q.masked_fill(~mask, -torch.inf).argmax(dim=1)


def linear_schedule(start_e: float, end_e: float, duration: int, t: int) -> float:
    slope = (end_e - start_e) / duration
    return max(slope * t + start_e, end_e)


class ReplayBuffer:
    """Flat observations, actions, rewards, the next observation's mask and whether it ended the episode."""

    def __init__(self, size: int, n_inputs: int, n_actions: int):
        self.obs = np.zeros((size, n_inputs), np.float32)
        self.next_obs = np.zeros((size, n_inputs), np.float32)
        self.actions = np.zeros(size, np.int64)
        self.rewards = np.zeros(size, np.float32)
        self.dones = np.zeros(size, np.float32)
        self.next_masks = np.zeros((size, n_actions), bool)
        self.size, self.pos, self.full = size, 0, False

    def add(self, obs, next_obs, actions, rewards, dones, next_masks) -> None:
        for i in range(len(actions)):
            p = self.pos
            self.obs[p], self.next_obs[p], self.actions[p] = obs[i], next_obs[i], actions[i]
            self.rewards[p], self.dones[p], self.next_masks[p] = rewards[i], dones[i], next_masks[i]
            self.pos = (p + 1) % self.size
            self.full = self.full or self.pos == 0

    def sample(self, n: int, rng: np.random.Generator):
        idx = rng.integers(0, self.size if self.full else self.pos, size=n)
        return tuple(torch.as_tensor(a[idx]) for a in (self.obs, self.actions, self.rewards, self.next_obs,
                                                       self.dones, self.next_masks))


def real_next(next_obs_flat: np.ndarray, next_mask: np.ndarray, infos: dict) -> tuple[np.ndarray, np.ndarray]:
    """The transitions' true next observations and masks: a finished env's are in ``final_obs``/``final_info``."""
    real_obs, real_mask = next_obs_flat.copy(), next_mask.copy()
    if "_final_obs" in infos:
        for i in np.flatnonzero(infos["_final_obs"]):
            real_obs[i] = flatten({k: v[None] for k, v in infos["final_obs"][i].items()})[0]
            real_mask[i] = infos["final_info"]["action_mask"][i]
    return real_obs, real_mask


def evaluate(q_network: QNetwork, args: Args) -> dict[str, float]:
    """Greedy episodes on fresh envs (seeds after the training ones): mean coverage and landing rate."""
    envs = make_envs(args, 10)
    obs, infos = envs.reset(seed=args.seed + 10_000)
    coverage, landed = [], []
    while len(coverage) < args.eval_episodes:
        with torch.no_grad():
            q = q_network(torch.as_tensor(flatten(obs)))
        actions = masked_argmax(q, torch.as_tensor(infos["action_mask"])).numpy()
        obs, _, terminations, truncations, infos = envs.step(actions)
        for i in np.flatnonzero(terminations | truncations):
            coverage.append(float(infos["final_info"]["coverage"][i]))
            landed.append(float(infos["final_info"]["landed"][i]))
    envs.close()
    return {"coverage": float(np.mean(coverage[:args.eval_episodes])),
            "landed": float(np.mean(landed[:args.eval_episodes]))}


def main(args: Args) -> dict[str, float]:
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    envs = make_envs(args, args.num_envs)
    n_actions = int(envs.single_action_space.n)
    obs, infos = envs.reset(seed=args.seed)
    obs_flat, mask = flatten(obs), infos["action_mask"]
    q_network = QNetwork(obs_flat.shape[1], n_actions, args.q_init)
    target_network = QNetwork(obs_flat.shape[1], n_actions, args.q_init)
    target_network.load_state_dict(q_network.state_dict())
    optimizer = torch.optim.Adam(q_network.parameters(), lr=args.learning_rate)
    rb = ReplayBuffer(args.buffer_size, obs_flat.shape[1], n_actions)
    start = time.time()
    steps = 0
    for iteration in range(args.total_timesteps // args.num_envs):
        epsilon = linear_schedule(args.start_e, args.end_e, int(args.exploration_fraction * args.total_timesteps),
                                  steps)
        with torch.no_grad():
            greedy = masked_argmax(q_network(torch.as_tensor(obs_flat)), torch.as_tensor(mask)).numpy()
        # Random actions are drawn among the allowed ones too: a masked action is not part of the task.
        random_actions = np.array([rng.choice(np.flatnonzero(row)) for row in mask])
        actions = np.where(rng.random(args.num_envs) < epsilon, random_actions, greedy)
        next_obs, rewards, terminations, truncations, infos = envs.step(actions)
        steps += args.num_envs
        next_flat, next_mask = flatten(next_obs), infos["action_mask"]
        real_obs, real_mask = real_next(next_flat, next_mask, infos)
        rb.add(obs_flat, real_obs, actions, rewards, terminations, real_mask)  # truncation bootstraps
        obs_flat, mask = next_flat, next_mask
        if steps > args.learning_starts and iteration % args.train_frequency == 0:
            b_obs, b_actions, b_rewards, b_next, b_dones, b_masks = rb.sample(args.batch_size, rng)
            with torch.no_grad():
                best = masked_argmax(q_network(b_next), b_masks)  # double DQN: online picks, target scores
                next_q = target_network(b_next).gather(1, best[:, None]).squeeze(1)
                td_target = b_rewards + args.gamma * next_q * (1.0 - b_dones)
            q = q_network(b_obs).gather(1, b_actions[:, None]).squeeze(1)
            loss = F.mse_loss(q, td_target)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            with torch.no_grad():
                for target_param, param in zip(target_network.parameters(), q_network.parameters(), strict=True):
                    target_param.mul_(1.0 - args.tau).add_(args.tau * param)
    envs.close()
    result = {"env_steps": steps, **evaluate(q_network, args), "seconds": time.time() - start}
    print(f"{args.env_id}: {steps} env steps in {result['seconds']:.0f} s; greedy over {args.eval_episodes} "
          f"episodes: coverage {result['coverage']:.1%}, landed {result['landed']:.0%}")
    return result


if __name__ == "__main__":
    main(parse_args())
