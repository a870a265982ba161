"""hrgl-bench: a benchmark for hierarchical RL on UAV coverage path planning."""

__version__ = "0.1.0"

# Before anything imports numpy or torch: they choose their CPU kernels once (see hrgl_bench.cpu_kernels).
from hrgl_bench.cpu_kernels import pin_cpu_kernels as _pin_cpu_kernels  # noqa: E402

_pin_cpu_kernels()

from hrgl_bench.envs import register_envs as _register_envs  # noqa: E402

_register_envs()
