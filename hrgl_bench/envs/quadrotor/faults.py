"""How a flight ends badly, read off the MuJoCo state: a diverged simulation, and what a contact means.

Pure functions of the state and the task's limits, so the flight loop's event handling
(:class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask`) only dispatches, and each rule can be tested on
a hand-made state."""

from __future__ import annotations

import mujoco
import numpy as np

from hrgl_bench.envs.quadrotor.config import Outcome, QuadrotorConfig
from hrgl_bench.envs.quadrotor.flight import WorldBox
from hrgl_bench.maps.gridmap import GridMap

BAD_STATE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                      mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL)
"""MuJoCo's bad-value warnings, checked every control tick: on each it resets the data (or zeroes a bad ctrl), so
a diverged state would otherwise reappear as a vehicle standing on the start pad."""
ALL_WARNINGS = tuple(w for name, w in mujoco.mjtWarning.__members__.items() if name.startswith("mjWARN_"))
"""Every warning: all are checked at the start and end of every action."""


def divergence_reason(warning_counts: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, quad: QuadrotorConfig,
                      world: WorldBox) -> str:
    """Empty if the state is sound, else why not (the checks every control tick cannot afford). ``qpos`` is the
    free joint's (x, y, z, quaternion), ``qvel`` its (linear, angular) velocity."""
    if warning_counts.any():
        raised = [warning.name for warning in ALL_WARNINGS if warning_counts[int(warning)]]
        return f"MuJoCo warning(s) {', '.join(raised)}"
    if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
        return "non-finite position or velocity"
    speed = float(np.linalg.norm(qvel[:3]))
    if speed > quad.divergence_speed:
        return f"speed {speed:.3g} m/s exceeds divergence_speed {quad.divergence_speed:g}"
    rate = float(np.abs(qvel[3:]).max())
    if rate > quad.divergence_rate:
        return f"body rate {rate:.3g} rad/s exceeds divergence_rate {quad.divergence_rate:g}"
    x, y, z = qpos[:3].tolist()
    if not (-world.x < x < world.x and -world.y < y < world.y and world.z_low < z < world.z_high):
        return f"left the world box at ({x:.3g}, {y:.3g}, {z:.3g})"
    return ""


def contact_outcome(contact_geoms: list[list[int]], vehicle_geoms: frozenset[int] | set[int], ground: int,
                    approach: float, cell: tuple[int, int], gmap: GridMap, landing_speed: float) -> Outcome | None:
    """What the vehicle's contacts mean: a collision if it touches anything but the ground, else a touchdown
    (:func:`touchdown`) if it touches the ground, else nothing (contacts between other bodies)."""
    touchdown_seen = False
    for g1, g2 in contact_geoms:
        if g1 in vehicle_geoms:
            other = g2
        elif g2 in vehicle_geoms:
            other = g1
        else:
            continue
        if other != ground:
            return Outcome.COLLISION
        touchdown_seen = True
    return touchdown(approach, cell, gmap, landing_speed) if touchdown_seen else None


def touchdown(speed: float, cell: tuple[int, int], gmap: GridMap, landing_speed: float) -> Outcome:
    """A ground contact at ``speed`` (m/s) in ``cell``: landed on a pad, a hard landing on one, or on the ground."""
    row, col = cell
    h, w = gmap.shape
    on_pad = 0 <= row < h and 0 <= col < w and bool(gmap.landing[row, col])
    if not on_pad:
        return Outcome.GROUND
    return Outcome.LANDED if speed <= landing_speed else Outcome.HARD_LANDING
