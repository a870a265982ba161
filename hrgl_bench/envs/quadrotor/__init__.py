"""MuJoCo quadrotor variant of the coverage task: vehicle, flight controller and map scenes.

dm_control picks its OpenGL backend when it is first imported, and on a headless machine an unset
``MUJOCO_GL`` makes it try GLFW, which warns that there is no display. So ``egl`` is chosen here, before
any submodule imports dm_control, unless the user set a backend or a display exists.
"""

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from hrgl_bench.envs.quadrotor.controller import (  # noqa: E402
    CascadedController,
    ControllerParams,
    Mixer,
    VehicleBinding,
    WaypointFollower,
)
from hrgl_bench.envs.quadrotor.scene import (  # noqa: E402
    MapFrame,
    Rect,
    SceneModel,
    SceneParams,
    build_scene,
    export_scene,
    merge_obstacle_rectangles,
    set_geom_rgba,
)
from hrgl_bench.envs.quadrotor.vehicle import (  # noqa: E402
    ROTOR_NAMES,
    VehicleParams,
    load_vehicle_mjcf,
    vehicle_xml_path,
)

__all__ = [
    "ROTOR_NAMES",
    "CascadedController",
    "ControllerParams",
    "MapFrame",
    "Mixer",
    "Rect",
    "SceneModel",
    "SceneParams",
    "VehicleBinding",
    "VehicleParams",
    "WaypointFollower",
    "build_scene",
    "export_scene",
    "load_vehicle_mjcf",
    "merge_obstacle_rectangles",
    "set_geom_rgba",
    "vehicle_xml_path",
]
