"""MuJoCo rendering benchmark: ``hrgl-bench bench render``, frames per second of a video's views and encoding.

Shadows, reflections and multisample antialiasing are off by default (see
:class:`~hrgl_bench.media.video.MujocoFrameRenderer`); on llvmpipe each of them costs about half the frame rate.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from hrgl_bench.media.mujoco_frames import DEFAULT_CAMERAS, MujocoFrameRenderer
from hrgl_bench.media.video import Frame, VideoWriter


def _rate(count: int, seconds: float) -> float:
    return count / seconds if seconds > 0 else float("inf")


def _fps(render: Callable[[int], Any], frames: int) -> float:
    """Frames per second of ``render(i)`` over ``frames`` calls, after one untimed warm-up call."""
    render(0)
    start = time.perf_counter()
    for i in range(frames):
        render(i)
    return _rate(frames, time.perf_counter() - start)


def _benchmark_overlay(model, target_geom_ids: np.ndarray | None,
                       frames: int) -> Callable[[int], dict[str, Any]]:
    """Render arguments of frame i for the benchmark: a 300-point trail, a subgoal and 20 landmarks, and, with
    target ids, a coverage layer that changes every frame (the merged target boxes are rebuilt each time)."""
    rng = np.random.default_rng(0)
    half = float(model.stat.extent) / 2
    trail = np.column_stack([np.linspace(-half, half, 300), np.sin(np.linspace(0, 6, 300)) * half / 2,
                             np.full(300, 10.0)])
    landmarks = [(float(x), float(y), 10.0) for x, y in rng.uniform(-half, half, size=(20, 2))]
    layers = None
    if target_geom_ids is not None:
        order = rng.permutation(np.flatnonzero(target_geom_ids.ravel() >= 0))
        layers = [np.isin(np.arange(target_geom_ids.size), order[: len(order) * i // max(frames, 1)],
                          invert=True).reshape(target_geom_ids.shape) for i in range(frames)]

    def overlay(i: int) -> dict[str, Any]:
        out: dict[str, Any] = {"trail": trail[: 2 + i % 299], "subgoal": (0.0, 0.0, 10.0), "landmarks": landmarks}
        if layers is not None:
            out["uncovered"] = layers[i % len(layers)]
        return out

    return overlay


def benchmark_render_fps(model, width: int = 640, height: int = 480, frames: int = 60,
                         cameras: Sequence[str] = DEFAULT_CAMERAS, *,
                         target_geom_ids: np.ndarray | None = None) -> dict[str, Any]:
    """Frames per second of rendering ``model`` headless, with a video's overlays (trail, subgoal, landmarks and,
    given ``target_geom_ids``, coverage): each camera alone, the side-by-side frame, H.264 encoding of those
    frames alone, and the whole pipeline (render + encode to MP4, what a video costs).

    ``seconds_per_minute_at_30fps`` is the wall time the pipeline needs for a 60 s flight video at 30 fps
    (1800 frames), physics excluded.
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    overlay = _benchmark_overlay(model, target_geom_ids, frames)
    out: dict[str, Any] = {"width": width, "height": height, "frames": frames, "views": {}}
    with MujocoFrameRenderer(model, width, height, cameras, target_geom_ids=target_geom_ids) as renderer, \
            tempfile.TemporaryDirectory() as tmp:
        out["gl_renderer"] = renderer.gl_renderer
        for camera in cameras:
            out["views"][camera] = _fps(lambda i, cam=camera: renderer.render_views(data, cameras=(cam,),
                                                                                    **overlay(i)), frames)
        composed: list[Frame] = []
        out["side_by_side_fps"] = _fps(lambda i: composed.append(renderer.render(data, **overlay(i))), frames)
        with VideoWriter(Path(tmp) / "encode.mp4", 30, renderer.size) as writer:
            out["encode_fps"] = _fps(lambda i: writer.write(composed[i % len(composed)]), frames)
        with VideoWriter(Path(tmp) / "pipeline.mp4", 30, renderer.size) as writer:
            out["pipeline_fps"] = _fps(lambda i: writer.write(renderer.render(data, **overlay(i))), frames)
    out["seconds_per_minute_at_30fps"] = 1800 / out["pipeline_fps"]
    return out


