"""The geometry a quadrotor task is bounded by: the world box outside which the simulation counts as diverged,
the Gymnasium spaces of the ``vehicle`` key and of each action mode, and the clamp that keeps a waypoint over
the map."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from hrgl_bench.envs.quadrotor.config import ActionMode, QuadrotorConfig
from hrgl_bench.envs.quadrotor.flight import WorldBox
from hrgl_bench.envs.quadrotor.routes import ROUTE_POINTS
from hrgl_bench.envs.quadrotor.scene import MapFrame
from hrgl_bench.maps.gridmap import GridMap

WORLD_HEADROOM = 50.0
"""Metres above the ceiling (or the tallest building) that the world box still allows."""


def world_box(frame: MapFrame, gmap: GridMap, margin_cells: float, ceiling: float) -> WorldBox:
    """The ground's extent (the map and ``margin_cells`` around it), from 1 m below ground to 50 m above the
    higher of the ceiling and the tallest building."""
    half_x, half_y = frame.half_extent
    margin = margin_cells * gmap.cell_size
    tallest = float(gmap.heights.max()) if gmap.obstacle.any() else 0.0
    return WorldBox(half_x + margin, half_y + margin, -1.0, max(ceiling, tallest) + WORLD_HEADROOM)


def vehicle_space(world: WorldBox, quad: QuadrotorConfig) -> gym.spaces.Box:
    """Bounds of the ``vehicle`` key (position, quaternion, linear and angular velocity): the world box, unit
    quaternions and the divergence limits, all of which end the episode before they are crossed."""
    speed, rate = quad.divergence_speed, quad.divergence_rate
    low = [-world.x, -world.y, world.z_low, -1.0, -1.0, -1.0, -1.0] + [-speed] * 3 + [-rate] * 3
    high = [world.x, world.y, world.z_high, 1.0, 1.0, 1.0, 1.0] + [speed] * 3 + [rate] * 3
    return gym.spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32)


def action_space(mode: ActionMode, frame: MapFrame, ceiling: float, num_actions: int) -> gym.spaces.Space:
    """Discrete moves; a waypoint offset in [-1, 1]^3; or a route of ROUTE_POINTS rows (x, y, z, pass radius) over
    the map, up to the ceiling, with a pass radius of at most one cell."""
    if mode is ActionMode.WAYPOINT:
        return gym.spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    if mode is ActionMode.ROUTE:
        half_x, half_y = frame.half_extent
        low = np.tile(np.array([-half_x, -half_y, 0.0, 0.0], dtype=np.float32), (ROUTE_POINTS, 1))
        high = np.tile(np.array([half_x, half_y, ceiling, frame.cell_size], dtype=np.float32), (ROUTE_POINTS, 1))
        return gym.spaces.Box(low, high, dtype=np.float32)
    return gym.spaces.Discrete(num_actions)


def clamp_target(target: np.ndarray, frame: MapFrame, shape: tuple[int, int], ceiling: float) -> np.ndarray:
    """``target`` (x, y, z), in place: held to the map's cell centres horizontally and to [0, ceiling] in height."""
    h, w = shape
    (x_lo, y_hi), (x_hi, y_lo) = frame.cell_to_xy(0, 0), frame.cell_to_xy(h - 1, w - 1)
    target[0] = min(max(target[0], x_lo), x_hi)
    target[1] = min(max(target[1], y_lo), y_hi)
    target[2] = min(max(target[2], 0.0), ceiling)
    return target
