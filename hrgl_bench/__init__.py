"""hrgl-bench: a benchmark for hierarchical RL on UAV coverage path planning."""

__version__ = "0.1.0"

# Before anything imports numpy or torch: they choose their CPU kernels once (see hrgl_bench.cpu_kernels).
from hrgl_bench.cpu_kernels import pin_cpu_kernels as _pin_cpu_kernels  # noqa: E402

_pin_cpu_kernels()

# Before anything imports numba: a cache keyed by the compiled modules' sources (see hrgl_bench.numba_cache).
from hrgl_bench.numba_cache import use_source_keyed_cache as _use_source_keyed_cache  # noqa: E402

_use_source_keyed_cache()

from hrgl_bench.envs import register_envs as _register_envs  # noqa: E402

_register_envs()
