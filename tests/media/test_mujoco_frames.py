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
from hrgl_bench.media.mujoco_frames import (  # noqa: E402
    FOOTPRINT_RGBA,
    LEGEND_HEIGHT,
    MujocoFrameRenderer,
    gl_backend,
    gl_info,
    gl_renderer_string,
    legend_entries,
    legend_strip,
)
from hrgl_bench.media.video import VideoWriter  # noqa: E402
from tests.media.helpers import read_video  # noqa: E402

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
        assert renderer.size == (2 * VIEW_W, VIEW_H + LEGEND_HEIGHT)
        assert renderer.gl_renderer
        x, y = scene.frame.cell_to_xy(4, 4)
        trail = np.array([[x - 20.0, y, 10.0], [x, y, 10.0], [x, y + 20.0, 10.0]])
        first = renderer.render(data, uncovered=uncovered, trail=trail, subgoal=(x, y, 10.0),
                                landmarks=[(0.0, 0.0, 10.0)], caption="t 0.0 s")
        uncovered[:] = False
        covered = renderer.render(data, uncovered=uncovered)
        plain = renderer.render(data)
    assert first.shape == covered.shape == (VIEW_H + LEGEND_HEIGHT, 2 * VIEW_W, 3)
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
    assert len(frames) == 4 and frames[0].shape == (VIEW_H + LEGEND_HEIGHT, 2 * VIEW_W, 3)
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


# --- the legend, the sensor footprint and the chase camera (issue 18) -----------------------------------------


def _near(frame: np.ndarray, rgba, tolerance: int = 40) -> np.ndarray:
    """(H, W) bool: pixels within ``tolerance`` of the colour per channel."""
    colour = np.array([round(255 * c) for c in rgba[:3]])
    return (np.abs(frame.astype(int) - colour) <= tolerance).all(axis=2)


def test_the_legend_names_every_colour_under_the_views():
    entries = legend_entries((0.95, 0.78, 0.1, 1.0), (0.2, 0.75, 0.3, 1.0))
    assert [label for label, _ in entries] == ["target", "covered", "sensor view", "trail", "subgoal", "landmark",
                                               "vehicle"]
    strip = legend_strip(640, entries)
    assert strip.shape == (LEGEND_HEIGHT, 640, 3)
    for label, rgba in entries:
        if rgba[3] == 1.0:  # an opaque colour's swatch is that colour
            assert _near(strip, rgba, 2).sum() >= 16, label


def test_the_footprint_is_drawn_on_the_ground_and_the_chase_view_shows_the_vehicle(urban_scene):
    scene, model, data = urban_scene
    x, y = scene.frame.cell_to_xy(*scene.start_cell)
    half = 2.5 * scene.frame.cell_size  # the 5x5 cells of Urban's sensor
    with MujocoFrameRenderer(model, VIEW_W, VIEW_H, legend=False) as renderer:
        assert renderer.size == (2 * VIEW_W, VIEW_H)
        plain = renderer.render(data)
        marked = renderer.render(data, footprint=(x, y, half))
    with MujocoFrameRenderer(model, VIEW_W, VIEW_H, legend=False, vehicle_body=None) as renderer:
        unmarked = renderer.render(data)
    # Where the vehicle's ball is: the pixels it changes, in each view.
    ball = (plain != unmarked).any(axis=2)
    outline = (marked != plain).any(axis=2)
    top_ball, chase_ball = np.argwhere(ball[:, :VIEW_W]), np.argwhere(ball[:, VIEW_W:])
    top_outline, chase_outline = np.argwhere(outline[:, :VIEW_W]), np.argwhere(outline[:, VIEW_W:])
    assert len(top_outline) >= 20 and len(chase_outline) >= 20 and len(top_ball) >= 2 and len(chase_ball) >= 4
    assert _near(marked[:, :VIEW_W][tuple(top_outline.T)][None], FOOTPRINT_RGBA, 80).mean() > 0.5
    # The outline surrounds the vehicle in the top view, and in the chase view too.
    for points, centre in ((top_outline, top_ball.mean(axis=0)), (chase_outline, chase_ball.mean(axis=0))):
        assert (points.min(axis=0) < centre).all() and (centre < points.max(axis=0)).all()
    # The chase view frames the vehicle: its ball near the centre of the view.
    centre = chase_ball.mean(axis=0)
    assert abs(centre[0] - VIEW_H / 2) < VIEW_H / 6 and abs(centre[1] - VIEW_W / 2) < VIEW_W / 6
    camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, scene.chase_camera_name)
    assert np.linalg.norm(model.cam_pos[camera]) == pytest.approx(scene.params.chase_distance)
