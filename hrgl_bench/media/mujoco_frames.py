"""Headless MuJoCo frames for rollout videos.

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
import importlib
import logging
import os
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from hrgl_bench.envs.quadrotor.scene import merge_obstacle_rectangles
from hrgl_bench.gl import default_headless_gl
from hrgl_bench.media.video import Frame, overlay_text, side_by_side

logger = logging.getLogger(__name__)

SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer")

_PROBE_XML = "<mujoco><visual><global offwidth='16' offheight='16'/></visual><worldbody/></mujoco>"


def _gl_strings() -> dict[str, str]:
    """GL_RENDERER / GL_VENDOR / GL_VERSION of the current context (PyOpenGL, installed with dm-control)."""
    # PyOpenGL (installed with dm-control) binds to the GL platform of the context current at its import: imported
    # here, once a context exists.
    from OpenGL import GL

    def read(name: int) -> str:
        value = GL.glGetString(name)
        return value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value or "")

    return {"renderer": read(GL.GL_RENDERER), "vendor": read(GL.GL_VENDOR), "version": read(GL.GL_VERSION)}


def gl_backend() -> str:
    """The GL backend this module opens contexts with: ``MUJOCO_GL`` when set, else ``glfw`` with a display and
    ``egl`` without. Chosen here, not by ``mujoco.Renderer``, because MuJoCo fixes its choice when it is first
    imported, and an import before ``MUJOCO_GL`` was set would otherwise leave a headless process with GLFW."""
    backend = os.environ.get("MUJOCO_GL", "").strip().lower()
    if backend in ("egl", "osmesa", "glfw"):
        return backend
    if backend:
        raise RuntimeError(f"MUJOCO_GL={backend!r} is not a backend for offscreen rendering here "
                           "(use egl, osmesa or glfw)")
    return "glfw" if os.environ.get("DISPLAY") else "egl"


def _gl_context(width: int, height: int):
    default_headless_gl()
    backend = gl_backend()
    try:
        # Only the chosen backend's module (mujoco.egl, mujoco.osmesa or mujoco.glfw) is imported: the others fail
        # to load without their libraries.
        context = importlib.import_module(f"mujoco.{backend}").GLContext(width, height)
        context.make_current()
    except Exception as exc:
        raise RuntimeError(f"cannot create an offscreen GL context with MUJOCO_GL={backend}: "
                           f"{type(exc).__name__}: {exc}") from exc
    return context


class OffscreenView:
    """One offscreen GL context with a MuJoCo scene and render context: what ``mujoco.Renderer`` holds, but on the
    context :func:`gl_backend` picks. ``multisamples`` sets the framebuffer's MSAA samples, a model option read
    only while the render context is made (set for that moment, then restored)."""

    def __init__(self, model, width: int, height: int, multisamples: int = 0, max_geom: int = 10_000):
        self.model, self.width, self.height = model, int(width), int(height)
        self._gl = _gl_context(self.width, self.height)
        old = int(model.vis.quality.offsamples)
        model.vis.quality.offsamples = int(multisamples)
        try:
            self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        finally:
            model.vis.quality.offsamples = old
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def update_scene(self, data, camera: str) -> None:
        camera_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if camera_id < 0:
            raise ValueError(f"camera {camera!r} is not in the model")
        self._camera.fixedcamid = camera_id
        mujoco.mjv_updateScene(self.model, data, self.option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL.value,
                               self.scene)

    def render(self) -> Frame:
        """The scene as an ``(height, width, 3)`` uint8 image, top row first."""
        self._gl.make_current()
        mujoco.mjr_render(self._rect, self.scene, self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
        return self._pixels[::-1].copy()  # GL's rows run bottom-up

    def gl_strings(self) -> dict[str, str]:
        self._gl.make_current()
        return _gl_strings()

    def close(self) -> None:
        if self._gl is not None:
            self._gl.make_current()
            self._context.free()
            self._gl.free()
            self._gl = None

    def __del__(self) -> None:
        # A view dropped without close() would leak its GL context; at interpreter exit the GL libraries may
        # already be gone, so failures here are ignored.
        with contextlib.suppress(Exception):
            self.close()


def gl_info() -> dict[str, str]:
    """Renderer, vendor and version of the GL that MuJoCo renders with here, and the backend; opens and frees a
    tiny offscreen context."""
    view = OffscreenView(mujoco.MjModel.from_xml_string(_PROBE_XML), 16, 16)
    try:
        info = view.gl_strings()
    finally:
        view.close()
    info["backend"] = gl_backend()
    return info


def gl_renderer_string() -> str:
    """``GL_RENDERER`` of MuJoCo's offscreen context, e.g. ``llvmpipe (LLVM 15.0.6, 256 bits)`` under Mesa."""
    return gl_info()["renderer"]


def is_software_renderer(renderer: str) -> bool:
    return any(name in renderer.lower() for name in SOFTWARE_RENDERERS)


def _log_renderer(renderer: str) -> None:
    if is_software_renderer(renderer):
        logger.warning("MuJoCo renders on a software GL implementation: %s (expect tens of fps at 640x480)",
                       renderer)
    else:
        logger.info("MuJoCo renders on GL renderer: %s", renderer)


DEFAULT_CAMERAS = ("top", "quadrotor/chase")
TRAIL_RGBA = (0.63, 0.12, 0.67, 1.0)
# Translucent, so a subgoal just ahead of the vehicle does not hide the chase view.
SUBGOAL_RGBA = (0.0, 0.8, 1.0, 0.6)
VEHICLE_RGBA = (1.0, 0.47, 0.0, 1.0)
VEHICLE_BODY = "quadrotor/airframe"
LANDMARK_RGBA = (0.6, 0.1, 0.75, 0.7)
MARKER_EXTENT_FRACTION = 0.025
# The trail is drawn as GL lines of this width: 300 capsules would cost llvmpipe more than the scene itself.
TRAIL_WIDTH_PX = 3.0
# Markers glow a little so they keep their colour on the shaded side, where plain lighting turns them near black.
MARKER_EMISSION = 0.6
# The sensor's footprint: the outline of the square of cells the camera sees now, just above the ground (above the
# flat target boxes); a filled sheet hid the coverage under it in the chase view.
FOOTPRINT_RGBA = (0.0, 0.9, 1.0, 1.0)
FOOTPRINT_Z = 0.4
FOOTPRINT_WIDTH_PX = 3.0
# In a view that follows the vehicle from tens of metres (the chase camera) the airframe is a few pixels: a ball of
# this radius marks it there (the top view's ball scales with the map instead).
CLOSE_VEHICLE_RADIUS = 0.6
LEGEND_HEIGHT = 16
"""Pixels of the legend strip under the views."""


def legend_entries(target_rgba: Sequence[float], covered_rgba: Sequence[float]) -> tuple[tuple[str, tuple], ...]:
    """What the colours of a MuJoCo frame mean, in the legend's order: (label, RGBA in [0, 1])."""
    return (("target", tuple(target_rgba)), ("covered", tuple(covered_rgba)), ("sensor view", FOOTPRINT_RGBA),
            ("trail", TRAIL_RGBA), ("subgoal", SUBGOAL_RGBA), ("landmark", LANDMARK_RGBA),
            ("vehicle", VEHICLE_RGBA))


def legend_strip(width: int, entries: Sequence[tuple[str, Sequence[float]]], height: int = LEGEND_HEIGHT) -> Frame:
    """A ``(height, width, 3)`` strip: a swatch and a label per entry, left to right (cut at the right edge)."""
    img = Image.new("RGB", (int(width), int(height)), (24, 24, 24))
    draw, font = ImageDraw.Draw(img), ImageFont.load_default()
    x, side = 4, max(4, height - 8)
    for label, rgba in entries:
        # Opaque swatches: a translucent colour is shown as it looks over the ground, mixed with white.
        alpha = float(rgba[3])
        colour = tuple(int(round(255 * (alpha * c + (1.0 - alpha) * 0.9))) for c in rgba[:3])
        top = (height - side) // 2
        draw.rectangle([x, top, x + side, top + side], fill=colour)
        draw.text((x + side + 3, top - 2), label, fill=(235, 235, 235), font=font)
        x += side + 3 + int(draw.textlength(label, font=font)) + 10
    return np.asarray(img, dtype=np.uint8).copy()


class MujocoFrameRenderer:
    """Render ``cameras`` of ``model`` at ``width`` x ``height`` each and join them side by side.

    Created lazily: no GL context exists until the first :meth:`render` (or :attr:`gl_renderer`), so build this
    object in the process that renders. It cannot be pickled (``__getstate__`` raises), because the EGL context it
    owns cannot cross a process boundary; give vector-env workers the model and let each make its own.

    Args:
        model: the compiled MjModel. Its offscreen buffer (``<visual><global offwidth offheight>``) must be at
            least ``width`` x ``height``.
        cameras: camera names (the scene's top-down ``top`` and the vehicle's ``quadrotor/chase`` by default).
        shadows, reflections: MuJoCo's render flags; off by default because on llvmpipe they cost most of the
            frame rate.
        multisamples: offscreen MSAA samples; 0 by default (4x MSAA halves llvmpipe's frame rate).
        target_geom_ids: ``(H, W)`` target geom ids (``SceneModel.target_geom_ids(model)``, -1 off-target), needed
            to draw coverage from the ``uncovered`` layer passed to :meth:`render`. Covered and uncovered targets are
            then drawn as few merged boxes (the per-cell target geoms are hidden while each frame's scene is built,
            and the model is left as it was): hundreds of per-cell boxes cost llvmpipe a third of the top view's
            frame time.
        marker_size: radius of the subgoal sphere, m (default 2.5 % of the model's extent, a few pixels in the
            top view); landmark cubes and the trail scale with it.
        max_trail_segments: longer trails are thinned evenly to this many segments.
        vehicle_body: body drawn as an orange ball in the ``vehicle_cameras`` views, where the real vehicle is a few
            pixels (the top view, and the chase view from its distance); default: the scene's airframe when the
            model has it, else none.
        legend: a strip under the views saying what each colour means (:func:`legend_entries`); :attr:`size`
            counts it.
    """

    def __init__(self, model, width: int = 640, height: int = 480, cameras: Sequence[str] = DEFAULT_CAMERAS, *,
                 shadows: bool = False, reflections: bool = False, multisamples: int = 0,
                 target_geom_ids: np.ndarray | None = None, target_rgba: Sequence[float] = (0.95, 0.78, 0.1, 1.0),
                 covered_rgba: Sequence[float] = (0.2, 0.75, 0.3, 1.0), marker_size: float | None = None,
                 max_trail_segments: int = 300, vehicle_body: str | None = VEHICLE_BODY,
                 vehicle_cameras: Sequence[str] = ("top", "quadrotor/chase"), legend: bool = True):
        if not cameras:
            raise ValueError("at least one camera is needed")
        missing = [c for c in cameras if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, c) < 0]
        if missing:
            names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
            raise ValueError(f"camera(s) {missing} not in the model (it has {names})")
        off_w, off_h = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
        if width > off_w or height > off_h:
            raise ValueError(f"{width}x{height} exceeds the model's offscreen buffer {off_w}x{off_h} "
                             "(<visual><global offwidth offheight>)")
        self.model = model
        self.width, self.height = int(width), int(height)
        self.cameras = tuple(cameras)
        self.shadows, self.reflections, self.multisamples = shadows, reflections, int(multisamples)
        self.target_geom_ids = None if target_geom_ids is None else np.asarray(target_geom_ids)
        self.target_rgba, self.covered_rgba = tuple(target_rgba), tuple(covered_rgba)
        self.marker_size = float(marker_size) if marker_size is not None else MARKER_EXTENT_FRACTION * float(
            model.stat.extent)
        self.max_trail_segments = int(max_trail_segments)
        self._vehicle_id = _vehicle_body_id(model, vehicle_body)
        self.vehicle_cameras = frozenset(vehicle_cameras)
        self.legend = bool(legend)
        self._legend: Frame | None = None
        self._renderer = None
        self._gl_renderer: str | None = None
        self._last_uncovered: np.ndarray | None = None
        self._target_boxes: list[tuple[np.ndarray, np.ndarray, Sequence[float]]] = []

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the side-by-side frame, the legend strip included when there is one."""
        return self.width * len(self.cameras), self.height + (LEGEND_HEIGHT if self.legend else 0)

    @property
    def gl_renderer(self) -> str:
        """The GL_RENDERER string of this renderer's context (creates the context if needed)."""
        self._ensure()
        assert self._gl_renderer is not None
        return self._gl_renderer

    def __getstate__(self):
        raise TypeError("MujocoFrameRenderer owns an offscreen GL (EGL) context, which cannot be pickled or sent to "
                        "another process; create the renderer inside the worker that renders (it makes its context "
                        "lazily on the first frame)")

    def _ensure(self):
        if self._renderer is None:
            renderer = OffscreenView(self.model, self.width, self.height, self.multisamples)
            flags = renderer.scene.flags
            flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(self.shadows)
            flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(self.reflections)
            self._gl_renderer = renderer.gl_strings()["renderer"]
            _log_renderer(self._gl_renderer)
            self._renderer = renderer
        return self._renderer

    def render_views(self, data, *, uncovered: np.ndarray | None = None, trail: np.ndarray | None = None,
                     subgoal: Sequence[float] | None = None, landmarks: Sequence[Sequence[float]] | None = None,
                     footprint: tuple[float, float, float] | None = None,
                     cameras: Sequence[str] | None = None) -> list[Frame]:
        """One ``(height, width, 3)`` uint8 image per camera (``cameras``, default all) of the state in ``data``.

        ``uncovered`` recolours the target cells (needs ``target_geom_ids``); ``trail`` ``(N, 3)`` world points are
        drawn as a tube, ``subgoal`` as a sphere and ``landmarks`` as cubes, all in world coordinates (a grid cell's
        centre is ``MapFrame.cell_to_xy`` at the flight altitude). ``footprint`` ``(x, y, half_width)`` is the
        sensor's ground footprint, drawn as a translucent square sheet on the ground.
        """
        renderer = self._ensure()
        if uncovered is not None:
            self._update_target_boxes(np.asarray(uncovered, dtype=bool))
        views = []
        for camera in self.cameras if cameras is None else cameras:
            self._update_scene(renderer, data, camera, hide_targets=uncovered is not None)
            if uncovered is not None:
                for centre, half, colour in self._target_boxes:
                    _add_shape(renderer.scene, mujoco.mjtGeom.mjGEOM_BOX, half, centre, colour, emission=0.0)
            self._add_markers(renderer.scene, trail, subgoal, landmarks)
            if footprint is not None:
                _add_square_outline(renderer.scene, footprint)
            if self._vehicle_id >= 0 and camera in self.vehicle_cameras:
                radius = 0.8 * self.marker_size if camera == "top" else CLOSE_VEHICLE_RADIUS
                _add_shape(renderer.scene, mujoco.mjtGeom.mjGEOM_SPHERE, [radius] * 3, data.xpos[self._vehicle_id],
                           VEHICLE_RGBA)
            views.append(renderer.render())
        return views

    def render(self, data, *, caption: str | None = None, **markers: Any) -> Frame:
        """The views of :meth:`render_views` side by side, with ``caption`` written top-left if given, over the
        legend strip."""
        frame = side_by_side(*self.render_views(data, **markers))
        frame = overlay_text(frame, caption) if caption else frame
        if not self.legend:
            return frame
        if self._legend is None:
            self._legend = legend_strip(frame.shape[1], legend_entries(self.target_rgba, self.covered_rgba))
        return np.concatenate([frame, self._legend], axis=0)

    def _update_scene(self, renderer, data, camera: str, *, hide_targets: bool) -> None:
        if not hide_targets:
            renderer.update_scene(data, camera)
            return
        # MuJoCo leaves geoms of alpha 0 out of the scene; the alpha goes back once the scene is built.
        ids = self._target_ids
        alpha = self.model.geom_rgba[ids, 3].copy()
        self.model.geom_rgba[ids, 3] = 0.0
        try:
            renderer.update_scene(data, camera)
        finally:
            self.model.geom_rgba[ids, 3] = alpha

    def _update_target_boxes(self, uncovered: np.ndarray) -> None:
        if self.target_geom_ids is None:
            raise ValueError("drawing coverage needs target_geom_ids (SceneModel.target_geom_ids(model))")
        if uncovered.shape != self.target_geom_ids.shape:
            raise ValueError(f"uncovered has shape {uncovered.shape}, the target ids {self.target_geom_ids.shape}")
        if self._last_uncovered is not None and np.array_equal(uncovered, self._last_uncovered):
            return
        targets = self.target_geom_ids >= 0
        self._target_boxes = [
            *_merged_boxes(self.model, self.target_geom_ids, targets & uncovered, self.target_rgba),
            *_merged_boxes(self.model, self.target_geom_ids, targets & ~uncovered, self.covered_rgba)]
        self._last_uncovered = uncovered.copy()

    @property
    def _target_ids(self) -> np.ndarray:
        assert self.target_geom_ids is not None
        return self.target_geom_ids[self.target_geom_ids >= 0]

    def _add_markers(self, scene, trail, subgoal, landmarks) -> None:
        size = self.marker_size
        if trail is not None:
            points = _thin_trail(np.asarray(trail, dtype=np.float64).reshape(-1, 3), self.max_trail_segments)
            for a, b in zip(points[:-1], points[1:], strict=True):
                if not _add_line(scene, a, b, TRAIL_RGBA, TRAIL_WIDTH_PX):
                    break
        for point in landmarks or ():
            _add_shape(scene, mujoco.mjtGeom.mjGEOM_BOX, [0.6 * size] * 3, point, LANDMARK_RGBA)
        if subgoal is not None:
            _add_shape(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [size] * 3, subgoal, SUBGOAL_RGBA)

    def close(self) -> None:
        """Free the GL context (a later render makes a new one)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> MujocoFrameRenderer:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()


def _vehicle_body_id(model, name: str | None) -> int:
    """Body id of ``name``; -1 for None, or for the default airframe name in a model without it."""
    if name is None:
        return -1
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if body < 0 and name != VEHICLE_BODY:
        raise ValueError(f"body {name!r} is not in the model")
    return body


def _merged_boxes(model, ids: np.ndarray, mask: np.ndarray,
                  colour: Sequence[float]) -> list[tuple[np.ndarray, np.ndarray, Sequence[float]]]:
    """(centre, half size, colour) of boxes covering the target geoms of ``mask``'s cells, merged into
    rectangles; each box spans its corner cells' geoms."""
    boxes = []
    for rect in merge_obstacle_rectangles(mask, np.zeros(mask.shape, dtype=np.float32)):
        first = ids[rect.row, rect.col]
        last = ids[rect.row + rect.n_rows - 1, rect.col + rect.n_cols - 1]
        a, b = model.geom_pos[first], model.geom_pos[last]
        half = np.abs(b - a) / 2 + model.geom_size[first]
        boxes.append(((a + b) / 2, half, colour))
    return boxes


def _thin_trail(points: np.ndarray, max_segments: int) -> np.ndarray:
    """At most ``max_segments + 1`` points, evenly spaced along the index, the first and last kept."""
    if len(points) <= max_segments + 1:
        return points
    keep = np.unique(np.linspace(0, len(points) - 1, max_segments + 1).round().astype(int))
    return points[keep]


def _next_geom(scene):
    """The scene's next free geom slot (counted as used), or None when the scene is full."""
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    scene.ngeom += 1
    return geom


def _add_line(scene, a: Sequence[float], b: Sequence[float], colour: Sequence[float], width_px: float) -> bool:
    """A GL line from ``a`` to ``b``; False when the scene has no geom left."""
    geom = _next_geom(scene)
    if geom is None:
        return False
    # The slot still holds last frame's geom (maybe a textured mesh); mjv_connector sets only the shape and pose,
    # so everything else is reset first.
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(colour, dtype=np.float32))
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width_px, np.asarray(a, dtype=np.float64),
                         np.asarray(b, dtype=np.float64))
    geom.emission = MARKER_EMISSION
    return True


def _add_square_outline(scene, footprint: tuple[float, float, float]) -> None:
    """The outline of the square ``(x, y, half_width)`` on the ground."""
    x, y, half = (float(v) for v in footprint)
    corners = [(x - half, y - half, FOOTPRINT_Z), (x + half, y - half, FOOTPRINT_Z),
               (x + half, y + half, FOOTPRINT_Z), (x - half, y + half, FOOTPRINT_Z)]
    for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
        if not _add_line(scene, a, b, FOOTPRINT_RGBA, FOOTPRINT_WIDTH_PX):
            return


def _add_shape(scene, geom_type, size: Sequence[float], pos: Sequence[float], colour: Sequence[float], *,
               emission: float = MARKER_EMISSION) -> None:
    geom = _next_geom(scene)
    if geom is not None:
        mujoco.mjv_initGeom(geom, geom_type, np.asarray(size, dtype=np.float64), np.asarray(pos, dtype=np.float64),
                            np.eye(3).ravel(), np.asarray(colour, dtype=np.float32))
        geom.emission = emission
