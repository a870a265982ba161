"""Headless (EGL) MuJoCo frames: the renderer's views, its GL report, laziness and checks, frames into an MP4."""

import os

# MuJoCo picks its GL backend when first imported; these tests render headless.
os.environ.setdefault("MUJOCO_GL", "egl")

import pickle  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from hrgl_bench.envs.quadrotor.scene import build_scene  # noqa: E402
from hrgl_bench.maps.loader import load_map  # noqa: E402
from hrgl_bench.media.mujoco_frames import MujocoFrameRenderer, gl_backend, gl_info, gl_renderer_string  # noqa: E402
from hrgl_bench.media.video import VideoWriter, read_video  # noqa: E402

VIEW_W, VIEW_H = 160, 120


def _not_blank(frame: np.ndarray) -> bool:
    return float(frame.std()) > 5.0


@pytest.fixture(scope="module")
def urban_scene():
    scene = build_scene(load_map("urban"))
    model = scene.compile()
    data = mujoco.MjData(model)
    joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, scene.free_joint_name)
    adr = model.jnt_qposadr[joint]
    data.qpos[adr: adr + 3] = scene.spawn_position(*scene.start_cell, altitude=10.0)
    mujoco.mj_forward(model, data)
    return scene, model, data


def test_gl_renderer_string_is_reported():
    name = gl_renderer_string()
    assert isinstance(name, str) and name.strip()
    info = gl_info()
    assert info["renderer"] == name and info["backend"] == gl_backend()
    if not os.environ.get("DISPLAY"):
        assert gl_backend() in ("egl", "osmesa")


def test_mujoco_views_side_by_side(urban_scene):
    scene, model, data = urban_scene
    ids = scene.target_geom_ids(model)
    rgba_before = model.geom_rgba.copy()
    uncovered = scene.gmap.target.copy()
    with MujocoFrameRenderer(model, VIEW_W, VIEW_H, target_geom_ids=ids) as renderer:
        assert renderer.size == (2 * VIEW_W, VIEW_H)
        assert renderer.gl_renderer
        x, y = scene.frame.cell_to_xy(4, 4)
        trail = np.array([[x - 20.0, y, 10.0], [x, y, 10.0], [x, y + 20.0, 10.0]])
        first = renderer.render(data, uncovered=uncovered, trail=trail, subgoal=(x, y, 10.0),
                                landmarks=[(0.0, 0.0, 10.0)], caption="t 0.0 s")
        uncovered[:] = False
        covered = renderer.render(data, uncovered=uncovered)
        plain = renderer.render(data)
    assert first.shape == covered.shape == (VIEW_H, 2 * VIEW_W, 3)
    top, chase = first[:, :VIEW_W], first[:, VIEW_W:]
    assert _not_blank(top) and _not_blank(chase)
    assert not np.array_equal(first[:, :VIEW_W], covered[:, :VIEW_W])  # coverage shows in the top view
    assert not np.array_equal(covered[:, :VIEW_W], plain[:, :VIEW_W])
    np.testing.assert_array_equal(model.geom_rgba, rgba_before)  # the model is left as it was


def test_mujoco_frames_to_mp4(urban_scene, tmp_path):
    _, model, data = urban_scene
    path = tmp_path / "mj.mp4"
    with MujocoFrameRenderer(model, VIEW_W, VIEW_H) as renderer, VideoWriter(path, 30, renderer.size) as writer:
        for _ in range(4):
            mujoco.mj_step(model, data)
            writer.write(renderer.render(data))
    _, frames = read_video(path)
    assert len(frames) == 4 and frames[0].shape == (VIEW_H, 2 * VIEW_W, 3)
    assert all(_not_blank(f) for f in frames)


def test_renderer_is_lazy_and_refuses_pickling(urban_scene):
    _, model, _ = urban_scene
    renderer = MujocoFrameRenderer(model, VIEW_W, VIEW_H)
    assert renderer._renderer is None  # no GL context until the first frame
    with pytest.raises(TypeError, match="inside the worker"):
        pickle.dumps(renderer)


def test_renderer_checks_cameras_and_size(urban_scene):
    _, model, _ = urban_scene
    with pytest.raises(ValueError, match="not in the model"):
        MujocoFrameRenderer(model, VIEW_W, VIEW_H, cameras=("top", "nope"))
    with pytest.raises(ValueError, match="offscreen buffer"):
        MujocoFrameRenderer(model, 10_000, VIEW_H)
