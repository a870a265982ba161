"""hrgl-bench: hierarchical RL benchmark for UAV coverage path planning."""

__version__ = "0.1.0"
