"""hrgl-bench: a benchmark for hierarchical RL on UAV coverage path planning."""

__version__ = "0.1.0"

from hrgl_bench.envs import register_envs as _register_envs  # noqa: E402

_register_envs()
