"""The one default of ``MUJOCO_GL``: EGL on a headless machine, unless the user chose a backend.

dm_control and MuJoCo's renderer pick their OpenGL backend when first imported, and with ``MUJOCO_GL`` unset
they try GLFW, which warns that there is no display. So :func:`default_headless_gl` runs before they are
imported: at the import of :mod:`hrgl_bench.envs.quadrotor` (which every MuJoCo module of the package sits
under), when the command line starts, and in each spawned worker that renders.
"""

import os


def default_headless_gl() -> None:
    """Choose ``egl`` when ``MUJOCO_GL`` is unset and there is no display; a user's choice or a display wins."""
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"
