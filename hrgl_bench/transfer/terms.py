"""The transfer's vocabulary: its modes, the two sides of a pair, the nominal variant, its default episode count and
its error. A module that imports nothing, so that the ``transfer`` and ``render`` parsers (every ``--help``) use
these names without loading the evaluation, torch or MuJoCo."""

from __future__ import annotations

MODES = ("discrete", "subgoal")
"""How a grid agent flies: its discrete actions as waypoints, or routes (a hierarchy's subgoals, any other policy's
next k moves)."""
GRID = "grid"
MUJOCO = "mujoco"
NOMINAL = "nominal"
"""The undisturbed flight (the first of :data:`~hrgl_bench.envs.quadrotor.disturbances.VARIANTS`)."""
DEFAULT_EPISODES = 10
"""Paired episodes per job and variant."""
MCAP_POSE_HZ = 20.0
"""Vehicle poses per simulated second in a MuJoCo rollout's MCAP log (``render --mcap-pose-hz``)."""
MCAP_IMAGE_HZ = 2.0
"""Camera frames per simulated second when an MCAP log takes them (``--mcap-image-hz``)."""


class TransferError(ValueError):
    """Bad input to the transfer or render commands (unknown suite or method, missing or unfitting checkpoint)."""
