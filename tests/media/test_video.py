"""Rollout videos: the MP4 writer, frame helpers and grid rollout rendering (MuJoCo frames: test_mujoco_frames)."""

import os

# MuJoCo picks its GL backend when first imported; these tests render headless.
os.environ.setdefault("MUJOCO_GL", "egl")


import numpy as np  # noqa: E402
import pytest  # noqa: E402

from hrgl_bench.agents.planners import make_reference_policy  # noqa: E402
from hrgl_bench.envs.config import task_config_for_map  # noqa: E402
from hrgl_bench.envs.grid.core import GridCore  # noqa: E402
from hrgl_bench.envs.grid.render import TITLE_PX, add_legend, map_legend  # noqa: E402
from hrgl_bench.maps.loader import load_map  # noqa: E402
from hrgl_bench.media.video import (
    PLAN_LEGEND,
    VideoWriter,
    draw_plan,
    overlay_text,
    render_grid_rollout,
    side_by_side,
)
from tests.media.helpers import read_video

BATTERY = 12


def _core() -> GridCore:
    return GridCore(task_config_for_map("urban", battery_range=(BATTERY, BATTERY)), 1, seed=0)


def _not_blank(frame: np.ndarray) -> bool:
    return float(frame.std()) > 5.0


# -- writer and composition ------------------------------------------------------------------------------------

def test_video_writer_round_trip_pads_odd_sizes(tmp_path):
    path = tmp_path / "odd.mp4"
    frames = []
    for i in range(7):
        frame = np.zeros((21, 33, 3), dtype=np.uint8)
        frame[:, : 4 + 4 * i] = (220, 40, 40)
        frames.append(frame)
    with VideoWriter(path, 10, (33, 21)) as writer:
        for frame in frames:
            writer.write(frame)
        with pytest.raises(ValueError, match="the video 33x21"):
            writer.write(np.zeros((20, 33, 3), dtype=np.uint8))
    meta, decoded = read_video(path)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert len(decoded) == 7 and decoded[0].shape == (22, 34, 3)  # one black row and column for yuv420p
    # Lossy, but the red band's width survives.
    assert decoded[6][10, 25, 0] > 150 and decoded[0][10, 25, 0] < 60


def test_side_by_side_and_overlay_text():
    a = np.full((10, 4, 3), 255, dtype=np.uint8)
    b = np.full((6, 5, 3), 100, dtype=np.uint8)
    joined = side_by_side(a, b, gap=2)
    assert joined.shape == (10, 11, 3)
    assert (joined[:, :4] == 255).all() and (joined[:6, 6:] == 100).all() and (joined[6:, 6:] == 0).all()
    text = overlay_text(np.zeros((40, 120, 3), dtype=np.uint8), "step 3\ncov 40%")
    assert text.shape == (40, 120, 3) and text.max() > 200
    with pytest.raises(ValueError):
        side_by_side()


def test_draw_plan_marks_subgoal_and_landmarks():
    frame = np.full((TITLE_PX + 64, 64, 3), 222, dtype=np.uint8)
    drawn = draw_plan(frame, cell_px=16, top=TITLE_PX, position=(0, 0), subgoal=(3, 3), landmarks=[(1, 2)])
    assert not np.array_equal(drawn, frame)
    cy, cx = TITLE_PX + 1 * 16 + 8, 2 * 16 + 8
    assert tuple(drawn[cy, cx]) != (222, 222, 222)  # the landmark diamond covers its cell centre


# -- grid rollouts ---------------------------------------------------------------------------------------------

def test_render_grid_rollout_to_mp4(tmp_path):
    path = tmp_path / "grid.mp4"
    calls = []

    def overlay(step):
        calls.append(step.step)
        return {"subgoal_cell": (2, 2 + step.step % 5), "landmarks": [(10, 10)]}

    report = render_grid_rollout(make_reference_policy("greedy"), _core(), path, fps=8, cell_px=8,
                                 overlay_fn=overlay)
    steps = int(report.episodes[0]["steps"])
    assert report.frames == steps + 1 == len(calls)
    gmap = load_map("urban")
    # The map, its title band and the colour legend below it, which names the plan's marks too.
    entries = [*map_legend(gmap, covered=True, trajectory=True, uav=True, footprint=True), *PLAN_LEGEND]
    legend_px = add_legend(np.zeros((1, gmap.shape[1] * 8, 3), dtype=np.uint8), entries).shape[0] - 1
    assert report.size == (gmap.shape[1] * 8, gmap.shape[0] * 8 + TITLE_PX + legend_px) and legend_px > 0
    meta, frames = read_video(path)
    assert len(frames) == report.frames
    assert (frames[0].shape[1], frames[0].shape[0]) == report.size
    assert meta["fps"] == pytest.approx(8)
    assert all(_not_blank(f) for f in frames)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0  # the flight shows


def test_render_grid_rollout_from_a_map_name(tmp_path):
    report = render_grid_rollout(make_reference_policy("random", seed=1), "urban", tmp_path / "m.mp4",
                                 cell_px=4, trail=5)
    assert report.frames == int(report.episodes[0]["steps"]) + 1
    assert len(read_video(tmp_path / "m.mp4")[1]) == report.frames


def test_a_video_appears_under_its_name_only_when_complete(tmp_path):
    from hrgl_bench.media.video import VideoWriter

    frame = np.zeros((16, 16, 3), dtype=np.uint8)
    target = tmp_path / "clip.mp4"
    with pytest.raises(RuntimeError, match="render failed"), VideoWriter(target, 10, (16, 16)) as writer:
        writer.write(frame)
        raise RuntimeError("render failed")
    assert list(tmp_path.iterdir()) == []  # neither a torn clip.mp4 nor the hidden partial file
    with VideoWriter(target, 10, (16, 16)) as writer:
        for _ in range(3):
            writer.write(frame)
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"] and target.stat().st_size > 0
