"""Adapters to other RL libraries, one module each; a module needs its library (an optional extra) only when imported:

* :mod:`hrgl_bench.integrations.sb3`: Stable-Baselines3's ``VecEnv`` over the batched grid core
  (``pip install 'hrgl-bench[sb3]'``).
"""
