"""MuJoCo quadrotor variant of the coverage task: config, energy, task, gym env, vehicle, controller and scenes.

dm_control and MuJoCo's renderer pick their OpenGL backend when first imported, and on a headless machine
an unset ``MUJOCO_GL`` makes them try GLFW, which warns that there is no display. So the package's one
default (:func:`hrgl_bench.gl.default_headless_gl`: ``egl`` unless the user set a backend or a display exists)
is applied here, before any submodule imports them.

The public names are loaded on first use, so that ``import hrgl_bench`` (which registers the gymnasium
ids of this variant) does not import MuJoCo or dm_control.
"""

import importlib

from hrgl_bench.gl import default_headless_gl

default_headless_gl()

_EXPORTS = {
    "ActionMode": "config", "EnergyParams": "config", "Outcome": "config", "QuadrotorConfig": "config",
    "ControllerParams": "controller", "Mixer": "controller",
    "VehicleBinding": "controller", "WaypointFollower": "controller", "bind_follower": "controller",
    "EnergyModel": "energy", "FlightCalibration": "energy", "calibrate_flight": "energy",
    "QuadrotorCoverageEnv": "env", "QuadrotorCoverageTask": "task", "QuadrotorCoverageDmEnv": "dm_env_adapter",
    "MapFrame": "scene", "Rect": "scene", "SceneModel": "scene", "SceneParams": "scene",
    "build_scene": "scene", "export_scene": "scene", "merge_obstacle_rectangles": "scene",
    "set_geom_rgba": "scene",
    "ROTOR_NAMES": "vehicle", "VehicleParams": "vehicle", "load_vehicle_mjcf": "vehicle",
    "vehicle_xml_path": "vehicle",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value
