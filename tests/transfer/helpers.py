"""The tiny run the transfer tests evaluate, and the settings they share."""

from hrgl_bench.transfer.render import VideoSettings

# A one-map suite with a budget of seconds and short episodes: what the transfer code reads is what a real run
# writes, only smaller.
SUITE = """
[suite]
description = "transfer test"
map = "urban"
milestone = 0.3
seeds = [0, 1]

[env]
battery_range = [12, 14]
max_steps = 14
subgoal_horizon = 4

[learner]
hidden_sizes = [32]
batch_size = 8
buffer_size = 500

[methods.hrl]
[methods.greedy]

[profiles.smoke]
total_env_steps = 16
num_envs = 2
eval_every = 16
eval_episodes = 1
eval_envs = 1
final_episodes = 1
learner = { learning_starts = 8, train_every = 8 }
hierarchy = { high = { learning_starts = 4 } }

[profiles.quick]
total_env_steps = 32
eval_every = 16

[profiles.standard]
total_env_steps = 48
eval_every = 24

[profiles.paper]
total_env_steps = 64
eval_every = 32
"""
EPISODES = 2
VIEW = VideoSettings(width=96, height=72, fps=10.0, speed=40.0)
