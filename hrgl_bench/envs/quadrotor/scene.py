"""MuJoCo scene of a :class:`GridMap`, built with dm_control's PyMJCF, with the quadrotor attached.

World frame (see :class:`MapFrame`): the origin is the centre of the map on the ground, x points east
(+col), y points north (-row, since row 0 is the top/north row), z up; a cell is ``cell_size`` metres square.

Contents and geom groups (a renderer's ``geomgroup`` flags can hide any group):

=====  ===============================================================  =========
group  geoms                                                            collides
=====  ===============================================================  =========
0      ground plane, obstacle boxes (merged rectangles of equal height)  yes
1      no-fly zones: translucent red volumes (merged rectangles)         no
2      target cells (one thin box per cell, recolourable), landing pads  no
       and the vehicle's visual shapes
3      the vehicle's collision shapes                                   yes
=====  ===============================================================  =========

Target geoms carry no material, so ``model.geom_rgba[id]`` is their colour at render time and can be changed
between frames; :meth:`SceneModel.target_geom_ids` maps cells to geom ids.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mjcf

from hrgl_bench.envs.quadrotor.vehicle import AIRFRAME_BODY, FREE_JOINT, VehicleParams, load_vehicle_mjcf
from hrgl_bench.maps.generator import target_eligible_cells
from hrgl_bench.maps.gridmap import GridMap

GROUP_SOLID, GROUP_NFZ, GROUP_MARKINGS, GROUP_VEHICLE_COLLISION = 0, 1, 2, 3
VEHICLE_NAMESPACE = "quadrotor"
TOP_CAMERA = "top"
CHASE_CAMERA = "chase"


@dataclass(frozen=True)
class Rect:
    """An axis-aligned block of grid cells: rows ``row .. row + n_rows - 1``, cols ``col .. col + n_cols - 1``,
    all of the same ``height`` (metres)."""

    row: int
    col: int
    n_rows: int
    n_cols: int
    height: float

    @property
    def area(self) -> int:
        return self.n_rows * self.n_cols

    @property
    def slices(self) -> tuple[slice, slice]:
        """Index expression selecting the rectangle's cells in a ``(H, W)`` layer."""
        return slice(self.row, self.row + self.n_rows), slice(self.col, self.col + self.n_cols)


def merge_obstacle_rectangles(obstacle: np.ndarray, heights: np.ndarray) -> list[Rect]:
    """Cover the ``obstacle`` cells exactly once with few rectangles of equal height (greedy).

    Row-major scan: at each uncovered obstacle cell grow two candidates, one rightwards first then downwards
    and one downwards first then rightwards, each only over uncovered obstacle cells of the same height, and
    keep the larger. No free cell is ever covered and no cell twice; the rectangle count is at most the
    obstacle cell count, and on blocky maps (buildings of several cells) far smaller.
    """
    obstacle = np.asarray(obstacle, dtype=bool)
    heights = np.asarray(heights)
    if obstacle.shape != heights.shape or obstacle.ndim != 2:
        raise ValueError(f"obstacle {obstacle.shape} and heights {heights.shape} must be the same 2-D shape")
    todo = obstacle.copy()
    rects: list[Rect] = []
    for r, c in zip(*np.nonzero(obstacle), strict=True):
        if not todo[r, c]:
            continue
        mergeable = todo & (heights == heights[r, c])
        n_rows, n_cols = _best_block(mergeable, int(r), int(c))
        todo[r:r + n_rows, c:c + n_cols] = False
        rects.append(Rect(int(r), int(c), n_rows, n_cols, float(heights[r, c])))
    return rects


def _best_block(mergeable: np.ndarray, r: int, c: int) -> tuple[int, int]:
    wide = _grow(mergeable, r, c)
    tall_t = _grow(mergeable.T, c, r)
    tall = (tall_t[1], tall_t[0])
    return wide if wide[0] * wide[1] >= tall[0] * tall[1] else tall


def _grow(mergeable: np.ndarray, r: int, c: int) -> tuple[int, int]:
    """Rows and cols of the block grown right along row ``r`` from ``(r, c)``, then down while rows fit."""
    row = mergeable[r, c:]
    n_cols = int(np.argmin(row)) if not row.all() else row.size
    n_rows = 1
    while r + n_rows < mergeable.shape[0] and mergeable[r + n_rows, c:c + n_cols].all():
        n_rows += 1
    return n_rows, n_cols


@dataclass(frozen=True)
class MapFrame:
    """The one grid <-> world convention: origin at the map centre, x east = +col, y north = -row.

    Cell ``(row, col)`` spans ``x in [x0, x0 + cell_size)`` and ``y in (y0 - cell_size, y0]`` with
    ``x0 = (col - n_cols / 2) * cell_size`` and ``y0 = (n_rows / 2 - row) * cell_size``; its centre is
    :meth:`cell_to_xy`. Both methods accept scalars or numpy arrays.
    """

    n_rows: int
    n_cols: int
    cell_size: float

    @classmethod
    def from_map(cls, gmap: GridMap) -> MapFrame:
        return cls(gmap.shape[0], gmap.shape[1], float(gmap.cell_size))

    @property
    def half_extent(self) -> tuple[float, float]:
        """Half the map's size along x (east) and y (north), metres."""
        return self.n_cols * self.cell_size / 2.0, self.n_rows * self.cell_size / 2.0

    def cell_to_xy(self, row, col):
        """World ``(x, y)`` of the centre of cell ``(row, col)``."""
        x = (np.asarray(col) + 0.5 - self.n_cols / 2.0) * self.cell_size
        y = (self.n_rows / 2.0 - np.asarray(row) - 0.5) * self.cell_size
        return (float(x), float(y)) if np.ndim(x) == 0 else (x, y)

    def xy_to_cell(self, x, y):
        """``(row, col)`` of the cell containing world point ``(x, y)``; may lie outside the map (see
        :meth:`contains`)."""
        col = np.floor(np.asarray(x) / self.cell_size + self.n_cols / 2.0).astype(int)
        row = np.floor(self.n_rows / 2.0 - np.asarray(y) / self.cell_size).astype(int)
        return (int(row), int(col)) if np.ndim(row) == 0 else (row, col)

    def contains(self, row, col):
        """Whether ``(row, col)`` is a cell of the map."""
        return (np.asarray(row) >= 0) & (np.asarray(row) < self.n_rows) & (np.asarray(col) >= 0) & (
            np.asarray(col) < self.n_cols)


Rgba = tuple[float, float, float, float]


@dataclass(frozen=True)
class SceneParams:
    """Options of :func:`build_scene`.

    Attributes:
        vehicle: the vehicle's physical parameters (also sets the physics options: timestep, air, gravity).
        margin_cells: ground beyond each map border, in cells.
        min_obstacle_height: height given to obstacle cells whose map height is 0 (a box needs a size), m.
        nfz_height: height of the no-fly-zone volumes, m; None means 1.25 x the tallest obstacle, >= 30 m.
        marking_thickness: thickness of the target boxes on the ground, m (landing pads are twice as thick).
        start_cell: the cell the vehicle stands on at the model's reference pose; None: the first landing
            cell in row-major order (or the map centre if there is none).
        offscreen_size: (width, height) of the offscreen framebuffer, pixels.
        camera_fovy: vertical field of view of both cameras, degrees.
        chase_distance: distance of the chase camera from the vehicle, m.
        chase_elevation: elevation of the chase camera above the vehicle's horizon, degrees.
        draw_targets: add the per-cell target geoms. Every geom costs MuJoCo kinematics time each step
            (about 6 us per step for the ~900 targets of a 64x64 map), so training without rendering may
            turn them off; ``target_geoms`` is then empty.
        *_rgba: colours; ``covered_rgba`` is the suggested colour of a target cell once seen.
    """

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    margin_cells: int = 2
    min_obstacle_height: float = 1.0
    nfz_height: float | None = None
    marking_thickness: float = 0.02
    start_cell: tuple[int, int] | None = None
    offscreen_size: tuple[int, int] = (1280, 960)
    camera_fovy: float = 45.0
    # 45 m at 60 degrees frames the vehicle with its whole sensor footprint (Urban's 5x5 cells) and the cells
    # around it, seen over the buildings west of it; at 8 m and 30 degrees the vehicle was ~30 px of a 480 px view,
    # and two cells of ground filled the rest.
    chase_distance: float = 45.0
    chase_elevation: float = 60.0
    draw_targets: bool = True
    obstacle_rgba: Rgba = (0.58, 0.56, 0.54, 1.0)
    nfz_rgba: Rgba = (0.9, 0.1, 0.1, 0.18)
    landing_rgba: Rgba = (0.15, 0.35, 0.9, 1.0)
    target_rgba: Rgba = (0.95, 0.78, 0.1, 1.0)
    covered_rgba: Rgba = (0.2, 0.75, 0.3, 1.0)

    def __post_init__(self) -> None:
        if self.margin_cells < 0 or self.min_obstacle_height <= 0 or self.marking_thickness <= 0:
            raise ValueError("margin_cells must be >= 0 and min_obstacle_height, marking_thickness > 0")
        if self.nfz_height is not None and self.nfz_height <= 0:
            raise ValueError(f"nfz_height must be positive, got {self.nfz_height}")
        if min(self.offscreen_size) <= 0 or not 0 < self.camera_fovy < 180 or self.chase_distance <= 0:
            raise ValueError("offscreen_size, camera_fovy and chase_distance must be positive (fovy < 180)")


@dataclass(frozen=True, eq=False)
class SceneModel:
    """A built scene: the PyMJCF root and handles to its named parts.

    Geom names are stable and survive :func:`export_scene`: ``obstacle_{i}`` (i indexes ``obstacle_rects``),
    ``nfz_{i}``, ``landing_{row}_{col}``, ``target_{row}_{col}``; the vehicle's elements are prefixed with
    ``quadrotor/`` (its body is ``quadrotor/airframe``, its rotor actuators ``quadrotor/thrust_{fr,rl,fl,rr}``).
    """

    root: mjcf.RootElement
    gmap: GridMap
    frame: MapFrame
    params: SceneParams
    vehicle: mjcf.RootElement
    vehicle_frame: mjcf.Element
    vehicle_joint: mjcf.Element
    obstacle_rects: tuple[Rect, ...]
    obstacle_geoms: tuple[mjcf.Element, ...]
    nfz_geoms: tuple[mjcf.Element, ...]
    landing_geoms: dict[tuple[int, int], mjcf.Element]
    target_geoms: dict[tuple[int, int], mjcf.Element]
    top_camera: mjcf.Element
    chase_camera: mjcf.Element
    start_cell: tuple[int, int]

    @property
    def airframe_body(self) -> str:
        """Full name of the vehicle body in the compiled model (for WaypointFollower / mj_name2id)."""
        return f"{VEHICLE_NAMESPACE}/{AIRFRAME_BODY}"

    @property
    def free_joint_name(self) -> str:
        """Full name of the vehicle's free joint in the compiled model (dm_control names it
        ``quadrotor/root/``)."""
        return self.vehicle_joint.full_identifier

    @property
    def top_camera_name(self) -> str:
        return self.top_camera.full_identifier

    @property
    def chase_camera_name(self) -> str:
        return self.chase_camera.full_identifier

    def compile(self) -> mujoco.MjModel:
        """Compile to a raw MjModel (dm_control users may call ``mjcf.Physics.from_mjcf_model(root)``)."""
        return mujoco.MjModel.from_xml_string(self.root.to_xml_string(), self.root.get_assets())

    def spawn_position(self, row: int, col: int, altitude: float = 0.0) -> np.ndarray:
        """Free-joint position of the vehicle standing on (altitude 0) or hovering above cell ``(row, col)``."""
        x, y = self.frame.cell_to_xy(row, col)
        return np.array([x, y, self.params.vehicle.rest_height + altitude])

    def target_geom_ids(self, model: mujoco.MjModel) -> np.ndarray:
        """``(H, W)`` int array of target geom ids in ``model`` (compiled from this scene), -1 off-target."""
        ids = np.full(self.gmap.shape, -1, dtype=np.int32)
        for (r, c), geom in self.target_geoms.items():
            ids[r, c] = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom.name)
        return ids


def set_geom_rgba(model: mujoco.MjModel, geom_ids: np.ndarray, rgba: Rgba) -> None:
    """Recolour geoms (e.g. ``target_geom_ids(model)[covered_mask]``); takes effect at the next render."""
    ids = np.asarray(geom_ids).ravel()
    model.geom_rgba[ids[ids >= 0]] = rgba


class TopView:
    """The task's top camera, rendered on demand: ``(height, width, 3)`` uint8 frames with the target geoms
    coloured by coverage (hidden off-target, ``target_rgba`` uncovered, ``covered_rgba`` covered). The GL
    renderer is made at the first frame, so a task that is never looked at never makes a GL context."""

    def __init__(self, scene: SceneModel, model: mujoco.MjModel, size: tuple[int, int]):
        self._scene, self._model, self._size = scene, model, size
        self._renderer: mujoco.Renderer | None = None
        self._target_ids: np.ndarray | None = None

    def render(self, data: mujoco.MjData, targets: np.ndarray, uncovered: np.ndarray) -> np.ndarray:
        """One frame of ``data``; ``targets`` and ``uncovered`` are the episode's (H, W) bool maps."""
        if self._renderer is None:
            height, width = self._size
            self._renderer = mujoco.Renderer(self._model, height, width)
            self._target_ids = self._scene.target_geom_ids(self._model)
        ids, params = self._target_ids, self._scene.params
        set_geom_rgba(self._model, ids[~targets], params.target_rgba[:3] + (0.0,))
        set_geom_rgba(self._model, ids[targets & uncovered], params.target_rgba)
        set_geom_rgba(self._model, ids[targets & ~uncovered], params.covered_rgba)
        self._renderer.update_scene(data, camera=self._scene.top_camera_name)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def build_task_scene(gmap: GridMap, vehicle: VehicleParams, render_size: tuple[int, int], render: bool,
                     random_targets_half_size: int | None) -> SceneModel:
    """A task's scene: target geoms only when ``render`` (they cost kinematics time every physics step, so they
    exist only when someone looks), and with random targets (``random_targets_half_size``, the sensor's half
    size) one geom on every cell that can hold a target, the others hidden per episode."""
    scene_map = gmap
    if render and random_targets_half_size is not None:
        eligible = target_eligible_cells(gmap, random_targets_half_size)
        scene_map = gmap.with_targets(eligible.copy())
    height, width = render_size
    defaults = SceneParams()
    offscreen = (max(defaults.offscreen_size[0], width), max(defaults.offscreen_size[1], height))
    return build_scene(scene_map, SceneParams(vehicle=vehicle, draw_targets=render, offscreen_size=offscreen))


def build_scene(gmap: GridMap, params: SceneParams | None = None) -> SceneModel:
    """Build the MuJoCo scene of ``gmap`` (see the module docstring) with the quadrotor standing on the start
    cell."""
    params = params or SceneParams()
    frame = MapFrame.from_map(gmap)
    root = mjcf.RootElement(model=_model_name(gmap.name))
    _configure(root, frame, params)
    _add_ground(root, frame, params)
    rects = tuple(merge_obstacle_rectangles(gmap.obstacle, gmap.heights))
    obstacle_geoms = tuple(_add_obstacle(root, frame, rect, i, params) for i, rect in enumerate(rects))
    nfz_geoms = _add_nfz(root, gmap, frame, params)
    target_mask = gmap.target if params.draw_targets else np.zeros(gmap.shape, dtype=bool)
    target_geoms = _add_cell_markings(root, target_mask, frame, "target", params.target_rgba,
                                      0.45, params.marking_thickness)
    landing_geoms = _add_cell_markings(root, gmap.landing, frame, "landing", params.landing_rgba,
                                       0.4, 2 * params.marking_thickness)
    _add_landing_marks(root, gmap.landing, frame, params)
    top_camera = _add_top_camera(root, frame, gmap, params)
    start = params.start_cell or _default_start(gmap)
    vehicle, vehicle_frame, joint, chase = _attach_vehicle(root, frame, start, params)
    return SceneModel(root=root, gmap=gmap, frame=frame, params=params, vehicle=vehicle,
                      vehicle_frame=vehicle_frame, vehicle_joint=joint, obstacle_rects=rects,
                      obstacle_geoms=obstacle_geoms,
                      nfz_geoms=nfz_geoms, landing_geoms=landing_geoms, target_geoms=target_geoms,
                      top_camera=top_camera, chase_camera=chase, start_cell=start)


def export_scene(gmap: GridMap, out_dir: str | Path, params: SceneParams | None = None) -> Path:
    """Write the scene's MJCF (and any asset files) into ``out_dir``; returns the XML path, which
    ``mujoco.MjModel.from_xml_path`` loads."""
    scene = build_scene(gmap, params)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    file_name = f"{scene.root.model}.xml"
    # dm_control writes the files itself: into a hidden staging folder beside them, each then renamed into
    # place, the XML last, so an interrupted export never leaves a torn file under a real name.
    staging = Path(tempfile.mkdtemp(dir=out_dir, prefix=".export-"))
    try:
        mjcf.export_with_assets(scene.root, str(staging), out_file_name=file_name)
        for path in sorted(staging.iterdir(), key=lambda p: p.name == file_name):
            os.replace(path, out_dir / path.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out_dir / file_name


def _model_name(name: str) -> str:
    return "hrgl_" + (re.sub(r"[^A-Za-z0-9_-]+", "_", name) or "map")


def _configure(root: mjcf.RootElement, frame: MapFrame, params: SceneParams) -> None:
    veh = params.vehicle
    root.compiler.angle = "radian"  # the vehicle XML uses radians; attachment keeps the root's setting
    root.option.timestep = veh.timestep
    root.option.gravity = [0.0, 0.0, -veh.gravity]
    root.option.density = veh.air_density
    root.option.viscosity = veh.air_viscosity
    root.option.integrator = "implicitfast"
    half_x, half_y = frame.half_extent
    extent = math.hypot(half_x, half_y) + params.margin_cells * frame.cell_size
    root.statistic.extent = extent
    root.statistic.center = [0.0, 0.0, 0.0]
    width, height = params.offscreen_size
    getattr(root.visual, "global").offwidth = width  # "global" is a Python keyword
    getattr(root.visual, "global").offheight = height
    # Clip planes are fractions of the extent: a near plane 0.05 m away lets the chase camera come close
    # to the vehicle, and a far plane of 4 extents still reaches the corners from the top camera.
    root.visual.map.znear = 0.05 / extent
    root.visual.map.zfar = 4.0
    # Three light sources add up: keep each dim so that light-grey roofs do not saturate to white.
    root.visual.headlight.ambient = [0.25, 0.25, 0.25]
    root.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    root.visual.headlight.specular = [0.05, 0.05, 0.05]
    root.visual.quality.shadowsize = 4096
    high = 2.0 * extent
    root.worldbody.add("light", name="sun", directional=True, pos=[0.3 * high, -0.5 * high, high],
                       dir=[-0.3, 0.5, -1.0], diffuse=[0.45, 0.45, 0.45], specular=[0.1, 0.1, 0.1],
                       castshadow=True)
    root.worldbody.add("light", name="fill", directional=True, pos=[0.0, 0.0, high], dir=[0.0, 0.0, -1.0],
                       diffuse=[0.15, 0.15, 0.15], specular=[0.0, 0.0, 0.0], castshadow=False)


def _add_ground(root: mjcf.RootElement, frame: MapFrame, params: SceneParams) -> mjcf.Element:
    cells_x = frame.n_cols + 2 * params.margin_cells
    cells_y = frame.n_rows + 2 * params.margin_cells
    checker = root.asset.add("texture", name="grid", type="2d", builtin="checker", width=64, height=64,
                             rgb1=[0.42, 0.46, 0.4], rgb2=[0.38, 0.42, 0.36])
    # A checker texture has two squares per repeat, so repeating it cells/2 times makes one square per cell;
    # the margin is whole cells, so the squares line up with the map's cells.
    material = root.asset.add("material", name="ground", texture=checker, texrepeat=[cells_x / 2, cells_y / 2],
                              reflectance=0.0)
    size = [cells_x * frame.cell_size / 2, cells_y * frame.cell_size / 2, frame.cell_size]
    return root.worldbody.add("geom", name="ground", type="plane", size=size, material=material,
                              group=GROUP_SOLID)


def _rect_box(frame: MapFrame, rect: Rect) -> tuple[list[float], list[float]]:
    """Centre (x, y) and half sizes (x, y) of a rectangle of cells."""
    x0, y0 = frame.cell_to_xy(rect.row, rect.col)
    x1, y1 = frame.cell_to_xy(rect.row + rect.n_rows - 1, rect.col + rect.n_cols - 1)
    half = [rect.n_cols * frame.cell_size / 2, rect.n_rows * frame.cell_size / 2]
    return [(x0 + x1) / 2, (y0 + y1) / 2], half


def _add_obstacle(root: mjcf.RootElement, frame: MapFrame, rect: Rect, index: int,
                  params: SceneParams) -> mjcf.Element:
    (x, y), (hx, hy) = _rect_box(frame, rect)
    height = max(rect.height, params.min_obstacle_height)
    return root.worldbody.add("geom", name=f"obstacle_{index}", type="box", pos=[x, y, height / 2],
                              size=[hx, hy, height / 2], rgba=list(params.obstacle_rgba), group=GROUP_SOLID)


def _nfz_height(gmap: GridMap, params: SceneParams) -> float:
    if params.nfz_height is not None:
        return params.nfz_height
    tallest = float(gmap.heights[gmap.obstacle].max()) if gmap.obstacle.any() else 0.0
    return max(30.0, 1.25 * tallest)


def _add_nfz(root: mjcf.RootElement, gmap: GridMap, frame: MapFrame,
             params: SceneParams) -> tuple[mjcf.Element, ...]:
    height = _nfz_height(gmap, params)
    rects = merge_obstacle_rectangles(gmap.nfz, np.zeros(gmap.shape, dtype=np.float32))
    geoms = []
    for i, rect in enumerate(rects):
        (x, y), (hx, hy) = _rect_box(frame, rect)
        geoms.append(root.worldbody.add("geom", name=f"nfz_{i}", type="box", pos=[x, y, height / 2],
                                        size=[hx, hy, height / 2], rgba=list(params.nfz_rgba),
                                        contype=0, conaffinity=0, group=GROUP_NFZ))
    return tuple(geoms)


def _add_cell_markings(root: mjcf.RootElement, mask: np.ndarray, frame: MapFrame, prefix: str, rgba: Rgba,
                       half_fraction: float, thickness: float) -> dict[tuple[int, int], mjcf.Element]:
    """One thin visual box per marked cell, ``half_fraction`` of a cell wide either side of the centre."""
    half = half_fraction * frame.cell_size
    geoms = {}
    for r, c in zip(*np.nonzero(mask), strict=True):
        x, y = frame.cell_to_xy(int(r), int(c))
        geoms[(int(r), int(c))] = root.worldbody.add(
            "geom", name=f"{prefix}_{r}_{c}", type="box", pos=[x, y, thickness / 2],
            size=[half, half, thickness / 2], rgba=list(rgba), contype=0, conaffinity=0, group=GROUP_MARKINGS)
    return geoms


def _add_landing_marks(root: mjcf.RootElement, landing: np.ndarray, frame: MapFrame,
                       params: SceneParams) -> None:
    # A white disc on each pad makes landing zones recognisable from any camera, not only by colour.
    radius = 0.2 * frame.cell_size
    z = 2 * params.marking_thickness + params.marking_thickness / 4
    for r, c in zip(*np.nonzero(landing), strict=True):
        x, y = frame.cell_to_xy(int(r), int(c))
        root.worldbody.add("geom", name=f"landing_mark_{r}_{c}", type="cylinder", pos=[x, y, z],
                           size=[radius, params.marking_thickness / 4], rgba=[0.95, 0.95, 0.95, 1.0],
                           contype=0, conaffinity=0, group=GROUP_MARKINGS)


def _add_top_camera(root: mjcf.RootElement, frame: MapFrame, gmap: GridMap,
                    params: SceneParams) -> mjcf.Element:
    half_x, half_y = frame.half_extent
    width, height = params.offscreen_size
    tan_half = math.tan(math.radians(params.camera_fovy) / 2)
    distance = max(half_y / tan_half, half_x / (tan_half * width / height))
    tallest = float(gmap.heights[gmap.obstacle].max()) if gmap.obstacle.any() else 0.0
    # The default camera orientation looks down -z with image up = +y (north), matching row 0 at the top.
    # 5 % extra keeps the border in view; the tallest roof is added so it is not cut at the edges.
    return root.worldbody.add("camera", name=TOP_CAMERA, pos=[0.0, 0.0, 1.05 * distance + tallest],
                              xyaxes=[1, 0, 0, 0, 1, 0], fovy=params.camera_fovy)


def _default_start(gmap: GridMap) -> tuple[int, int]:
    landing = np.argwhere(gmap.landing)
    if len(landing):
        return int(landing[0][0]), int(landing[0][1])
    return gmap.shape[0] // 2, gmap.shape[1] // 2


def _attach_vehicle(root: mjcf.RootElement, frame: MapFrame, start: tuple[int, int],
                    params: SceneParams) -> tuple[mjcf.RootElement, mjcf.Element, mjcf.Element, mjcf.Element]:
    vehicle = load_vehicle_mjcf(params.vehicle)
    vehicle.model = VEHICLE_NAMESPACE
    # A free joint is only allowed in a top-level body, and an attached model's bodies hang from the
    # attachment frame; so the vehicle's own free joint moves onto that frame.
    vehicle.find("joint", FREE_JOINT).remove()
    airframe = vehicle.find("body", AIRFRAME_BODY)
    airframe.pos = [0.0, 0.0, 0.0]
    elevation = math.radians(params.chase_elevation)
    back, up = params.chase_distance * math.cos(elevation), params.chase_distance * math.sin(elevation)
    # trackcom keeps this offset and orientation in the world frame: the camera stays west of the vehicle,
    # looking east and down at it, whatever the vehicle's attitude. (An attachment frame takes no cameras,
    # so it goes into the airframe before attaching.)
    chase = airframe.add("camera", name=CHASE_CAMERA, mode="trackcom", pos=[-back, 0.0, up],
                         xyaxes=[0, -1, 0, math.sin(elevation), 0, math.cos(elevation)],
                         fovy=params.camera_fovy)
    x, y = frame.cell_to_xy(*start)
    attachment = root.worldbody.attach(vehicle)
    attachment.pos = [x, y, params.vehicle.rest_height]
    joint = attachment.add("freejoint", name=FREE_JOINT)
    return vehicle, attachment, joint, chase
