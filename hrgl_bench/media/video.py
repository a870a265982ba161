"""Rollout videos: an H.264 MP4 writer, frame composition, grid rollout rendering and headless MuJoCo frames.

* :class:`VideoWriter` pipes RGB frames into the ffmpeg that imageio-ffmpeg bundles (libx264, yuv420p). Odd frame
  sizes are padded by one black row/column, since yuv420p needs even sizes; frames are never rescaled.
* :func:`render_grid_rollout` draws every step of a grid rollout with
  :func:`hrgl_bench.envs.grid.render.render_map_rgb` (covered cells tinted, the trajectory trail, the footprint)
  plus the
  current subgoal and landmarks an ``overlay_fn`` reports.
* :class:`MujocoFrameRenderer` renders named cameras of a MuJoCo model offscreen (``MUJOCO_GL=egl`` headless:
  Mesa's llvmpipe on CPU machines, the GPU's EGL on NVIDIA ones) and puts the views side by side. Its GL context
  is created on the first frame, in the process that renders, and the object refuses to be pickled: an EGL
  context cannot cross a process boundary, so vector-env workers must build their own renderer.
* :func:`gl_renderer_string` / :func:`gl_info` report which GL implementation renders, so a software fallback
  is visible; the renderer logs it too (a warning when it is a software rasteriser).

Speed (see :func:`hrgl_bench.bench.render.benchmark_render_fps`): shadows, reflections and multisample
antialiasing are off by default; on llvmpipe each of them costs about half the frame rate or more.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from hrgl_bench.envs.grid.render import TITLE_PX, LegendEntry, render_map_rgb
from hrgl_bench.extras import MissingExtraError, install_hint
from hrgl_bench.media.mcap_log import grid_core_for, iter_grid_steps

Frame = np.ndarray
Cell = tuple[int, int]


# ---------------------------------------------------------------------------------------------------------------
# MP4 writing
# ---------------------------------------------------------------------------------------------------------------

def check_frame(frame: np.ndarray) -> np.ndarray:
    arr = np.asarray(frame)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB frame, got {arr.dtype} {arr.shape}")
    return arr


def pad_to(frame: Frame, width: int, height: int, colour: Sequence[int] = (0, 0, 0)) -> Frame:
    """``frame`` on a ``width`` x ``height`` canvas of ``colour``, anchored top-left (never cropped)."""
    arr = check_frame(frame)
    h, w = arr.shape[:2]
    if h > height or w > width:
        raise ValueError(f"a {w}x{h} frame does not fit in {width}x{height}")
    if (h, w) == (height, width):
        return arr
    canvas = np.empty((height, width, 3), dtype=np.uint8)
    canvas[:] = np.asarray(colour, dtype=np.uint8)
    canvas[:h, :w] = arr
    return canvas


def even_size(width: int, height: int) -> tuple[int, int]:
    return width + width % 2, height + height % 2


class VideoExtraMissing(MissingExtraError):
    """An MP4 was asked for without imageio-ffmpeg (the ``video`` extra); the message is one line saying so."""


def imageio_ffmpeg():
    """imageio-ffmpeg, or :class:`VideoExtraMissing` (a video is the only thing that needs it)."""
    try:
        import imageio_ffmpeg as module
    except ModuleNotFoundError:
        raise VideoExtraMissing("writing or reading an MP4 needs imageio-ffmpeg, the video extra: "
                                f"{install_hint('video')}") from None
    return module


class VideoWriter:
    """Write RGB frames of one fixed ``size = (width, height)`` to an H.264 MP4 at ``fps``.

    ``crf`` is x264's constant rate factor (lower is better quality; 23 is x264's default) and ``preset`` its
    speed preset; "superfast" encodes 1280x480 at about 170 fps here, so it takes a small share of the CPU that
    rendering needs (the ffmpeg process runs beside the renderer). Use as a context manager or call
    :meth:`close`, which waits for ffmpeg to finish the file.
    """

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int], *, crf: int = 23,
                 preset: str = "superfast"):
        ffmpeg = imageio_ffmpeg()

        width, height = (int(v) for v in size)
        if width < 1 or height < 1:
            raise ValueError(f"size must be positive (width, height), got {size}")
        if fps <= 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = float(fps)
        self.size = (width, height)
        self.encoded_size = even_size(width, height)
        self.frames = 0
        # ffmpeg writes a hidden file beside the target, renamed over it once the video is complete, so an
        # interrupted render never leaves a torn MP4 under the real name (as every other file the project writes).
        self._partial = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        # macro_block_size=1: ffmpeg must not rescale frames; sizes are made even above instead.
        self._gen = ffmpeg.write_frames(
            str(self._partial), self.encoded_size, fps=self.fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", macro_block_size=1, quality=None, ffmpeg_log_level="error",
            output_params=["-crf", str(int(crf)), "-preset", preset, "-movflags", "+faststart"])
        self._gen.send(None)
        self._closed = False

    def write(self, frame: Frame) -> None:
        if self._closed:
            raise RuntimeError(f"{self.path}: the video writer is closed")
        arr = check_frame(frame)
        if (arr.shape[1], arr.shape[0]) != self.size:
            raise ValueError(f"frame is {arr.shape[1]}x{arr.shape[0]}, the video {self.size[0]}x{self.size[1]}")
        self._gen.send(np.ascontiguousarray(pad_to(arr, *self.encoded_size)).tobytes())
        self.frames += 1

    def close(self) -> None:
        """Finish the file and move it to its name."""
        if not self._closed:
            self._closed = True
            self._gen.close()
            os.replace(self._partial, self.path)

    def abort(self) -> None:
        """Stop ffmpeg and remove the unfinished file; the target name is left as it was."""
        if not self._closed:
            self._closed = True
            with contextlib.suppress(Exception):
                self._gen.close()
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._partial)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


# ---------------------------------------------------------------------------------------------------------------
# Frame composition
# ---------------------------------------------------------------------------------------------------------------

def side_by_side(*frames: Frame, gap: int = 0, colour: Sequence[int] = (0, 0, 0)) -> Frame:
    """Frames left to right, top-aligned on a canvas as tall as the tallest, ``gap`` pixels apart."""
    if not frames:
        raise ValueError("side_by_side needs at least one frame")
    arrs = [check_frame(f) for f in frames]
    height = max(a.shape[0] for a in arrs)
    width = sum(a.shape[1] for a in arrs) + gap * (len(arrs) - 1)
    canvas = np.empty((height, width, 3), dtype=np.uint8)
    canvas[:] = np.asarray(colour, dtype=np.uint8)
    x = 0
    for a in arrs:
        canvas[: a.shape[0], x: x + a.shape[1]] = a
        x += a.shape[1] + gap
    return canvas


def overlay_text(frame: Frame, text: str, xy: tuple[int, int] = (4, 4), *,
                 colour: Sequence[int] = (255, 255, 255), background: Sequence[int] | None = (0, 0, 0),
                 padding: int = 2) -> Frame:
    """A copy of ``frame`` with ``text`` (may hold newlines) at ``xy``, on a ``background`` box unless None."""
    img = Image.fromarray(check_frame(frame).copy())
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    box = draw.multiline_textbbox(xy, text, font=font)
    if background is not None:
        draw.rectangle([box[0] - padding, box[1] - padding, box[2] + padding, box[3] + padding],
                       fill=tuple(int(v) for v in background))
    draw.multiline_text(xy, text, fill=tuple(int(v) for v in colour), font=font)
    return np.asarray(img, dtype=np.uint8).copy()


# ---------------------------------------------------------------------------------------------------------------
# Grid rollouts
# ---------------------------------------------------------------------------------------------------------------

SUBGOAL_RGB = (0, 200, 255)
LANDMARK_RGB = (150, 20, 190)
PLAN_LINE_RGB = (0, 200, 255)
PLAN_LEGEND = (LegendEntry("subgoal", SUBGOAL_RGB, "ring"), LegendEntry("landmark", LANDMARK_RGB, "diamond"))
"""The legend entries of what :func:`draw_plan` adds."""


def _cell_centre_px(cell: Cell, cell_px: int, top: int) -> tuple[float, float]:
    # The same pixel centre render_map_rgb uses for the UAV and the trail.
    return (cell[1] + 0.5) * cell_px - 0.5, top + (cell[0] + 0.5) * cell_px - 0.5


def draw_plan(frame: Frame, *, cell_px: int, top: int, position: Cell | None = None, subgoal: Cell | None = None,
              landmarks: Sequence[Cell] = ()) -> Frame:
    """Draw landmarks (small diamonds), the subgoal (a ring) and a line from ``position`` to the subgoal onto a
    :func:`render_map_rgb` frame whose map starts ``top`` pixels down."""
    img = Image.fromarray(check_frame(frame).copy())
    draw = ImageDraw.Draw(img)
    width = max(1, cell_px // 8)
    d = max(2.0, cell_px * 0.3)
    for cell in landmarks:
        x, y = _cell_centre_px(cell, cell_px, top)
        draw.polygon([(x, y - d), (x + d, y), (x, y + d), (x - d, y)], fill=LANDMARK_RGB, outline=(255, 255, 255))
    if subgoal is not None:
        gx, gy = _cell_centre_px(subgoal, cell_px, top)
        if position is not None:
            draw.line([_cell_centre_px(position, cell_px, top), (gx, gy)], fill=PLAN_LINE_RGB, width=width)
        r = max(3.0, cell_px * 0.45)
        draw.ellipse([gx - r, gy - r, gx + r, gy + r], outline=SUBGOAL_RGB, width=max(2, cell_px // 5))
    return np.asarray(img, dtype=np.uint8).copy()


def grid_step_frame(step, *, cell_px: int = 16, trail: int | None = None,
                    overlay: Mapping[str, Any] | None = None, title: bool = True, legend: bool = True) -> Frame:
    """One video frame of a :class:`~hrgl_bench.media.mcap_log.GridStep`: the map with coverage, the last
    ``trail`` cells of the path (all when None), the UAV and its footprint, the overlay's plan, and a colour
    legend below (the plan's entries whenever an overlay is given, so every frame of a video has one size)."""
    core = step.core
    path = step.trajectory if trail is None else step.trajectory[-(trail + 1):]
    caption = (f"{core.map.name} ep {step.episode} step {step.step} "
               f"cov {step.metrics['coverage']:.0%}") if title else None
    frame = render_map_rgb(core.map, uncovered=step.uncovered, position=step.cell, trajectory=path,
                           footprint_half_size=core.config.sensor_half_size, cell_px=cell_px, title=caption,
                           targets=step.targets, legend=legend, legend_extra=PLAN_LEGEND if overlay is not None else ())
    if overlay:
        frame = draw_plan(frame, cell_px=cell_px, top=TITLE_PX if title else 0, position=step.cell,
                          subgoal=overlay.get("subgoal_cell"), landmarks=overlay.get("landmarks") or ())
    return frame


@dataclass
class VideoReport:
    path: Path
    frames: int
    size: tuple[int, int]
    fps: float
    wall_seconds: float
    episodes: list[dict[str, Any]] = field(default_factory=list)
    gl_renderer: str | None = None


def render_grid_rollout(policy, core_or_map: Any, out_path: str | Path, *, episodes: int = 1, fps: float = 5.0,
                        cell_px: int = 16, seed: int = 0, trail: int | None = None,
                        overlay_fn: Callable[[Any], Mapping[str, Any]] | None = None) -> VideoReport:
    """Roll ``policy`` out on a grid core (or a map name: a one-env core with the map's default task, seeded
    ``seed``) and write one frame per step, episodes back to back, to an MP4.

    ``overlay_fn(step) -> {"subgoal_cell": (r, c) | None, "landmarks": [(r, c), ...]}`` is called with each
    :class:`~hrgl_bench.media.mcap_log.GridStep` and supplies what the policy plans (policies keep that in their
    own state; a closure over the agent can read it). Without it no plan is drawn.
    """
    core = grid_core_for(core_or_map, seed)
    start = time.perf_counter()
    writer: VideoWriter | None = None
    report = VideoReport(Path(out_path), 0, (0, 0), float(fps), 0.0)
    try:
        for step in iter_grid_steps(policy, core, episodes):
            overlay = overlay_fn(step) if overlay_fn is not None else None
            frame = grid_step_frame(step, cell_px=cell_px, trail=trail, overlay=overlay)
            if writer is None:
                writer = VideoWriter(out_path, fps, (frame.shape[1], frame.shape[0]))
                report.size = writer.size
            writer.write(frame)
            if step.done:
                report.episodes.append(dict(step.metrics))
    finally:
        if writer is not None:
            writer.close()
            report.frames = writer.frames
    report.wall_seconds = time.perf_counter() - start
    return report
