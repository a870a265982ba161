"""Rollouts as MCAP files that Foxglove opens: the writer and a grid rollout recorder. The topics and message
pieces are in :mod:`hrgl_bench.media.mcap_messages`, the fault-tolerant reader in :mod:`hrgl_bench.media.mcap_read`.

File layout (JSON-schema encoding, ``json`` message encoding, chunked, zstd by default):

===================  ==========================  ==============================================================
topic                schema                      content
===================  ==========================  ==============================================================
``/tf``              foxglove.FrameTransform     ``world`` -> ``uav`` at every step
``/uav/pose``        foxglove.PoseInFrame        the vehicle pose in ``world`` at every step
``/uav/body``        foxglove.SceneUpdate        a box locked to the ``uav`` frame, once
``/map/layers``      foxglove.Grid               static layers once: obstacle, nfz, landing, target (uint8 0/1)
                                                 and height (float32, m)
``/map/coverage``    foxglove.Grid               field ``coverage`` (uint8): 0 no target, 1 covered, 2 uncovered;
                                                 whenever it changes
``/map/obstacles``   foxglove.SceneUpdate        obstacle boxes with their heights, once
``/map/nfz``         foxglove.SceneUpdate        translucent no-fly-zone volumes, once
``/plan``            foxglove.SceneUpdate        entity ``subgoal`` (sphere + label) and ``landmarks`` (cubes +
                                                 labels), whenever they change; absent ones are deleted
``/action``          hrgl_bench.Action           the step's action
``/metrics``         hrgl_bench.Metrics          the running metrics, one top-level key per metric
``/camera/image``    foxglove.CompressedImage    optional camera frames (JPEG or PNG)
``/episode/summary`` hrgl_bench.EpisodeSummary   final metrics, from :meth:`RolloutLogger.log_episode_summary`
===================  ==========================  ==============================================================

World frame: :class:`~hrgl_bench.envs.quadrotor.scene.MapFrame`, the MuJoCo scene's convention (origin at the map
centre on the ground, x east = +col, y north = -row, z up), so grid and MuJoCo rollouts of a map overlay exactly.
Grid rollouts fly at the logger's nominal ``altitude``.

Faults: chunks are small (64 KiB uncompressed by default) and every finished chunk is flushed to the operating
system at once, so a process that dies mid-rollout (exception, ``kill -9``, ``os._exit``) leaves a file whose
complete chunks :func:`~hrgl_bench.media.mcap_read.read_mcap` still recovers; a rollout that raises inside ``with
RolloutLogger(...)`` is closed properly and marked ``aborted`` in its ``rollout`` metadata record.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer

from hrgl_bench import __version__
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.quadrotor.scene import MapFrame, SceneParams, merge_obstacle_rectangles
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.media import foxglove_schemas as fs
from hrgl_bench.media.mcap_messages import (
    COVERAGE_FIELDS,
    ROLLOUT_METADATA,
    STATIC_CELL_STRIDE,
    STATIC_FIELDS,
    STATIC_METADATA,
    TOPIC_ACTION,
    TOPIC_BODY,
    TOPIC_COVERAGE,
    TOPIC_IMAGE,
    TOPIC_MAP,
    TOPIC_METRICS,
    TOPIC_NFZ,
    TOPIC_OBSTACLES,
    TOPIC_PLAN,
    TOPIC_POSE,
    TOPIC_SUMMARY,
    TOPIC_TF,
    UAV_FRAME,
    WORLD_FRAME,
    Cell,
    Json,
    action_message,
    b64,
    coverage_bytes,
    cube,
    encode_image,
    grid_message,
    nfz_volume_height,
    pose_json,
    quat_json,
    quaternion_wxyz,
    rgba,
    scene_entity,
    stamp,
    static_layers_bytes,
    text,
    to_json_value,
    vec3,
)
from hrgl_bench.rollout import Began, rollout

DEFAULT_CHUNK_SIZE = 64 * 1024
DEFAULT_ALTITUDE = 10.0
# The coverage grid floats just above the static layers so the two planes do not z-fight in Foxglove's 3D panel.
COVERAGE_Z = 0.1
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
_SCENE_DEFAULTS = SceneParams()
_SUBGOAL_RGBA = (1.0, 0.45, 0.0, 0.9)
_LANDMARK_RGBA = (0.6, 0.1, 0.75, 0.9)
_UAV_RGBA = (1.0, 0.5, 0.0, 1.0)


# ---------------------------------------------------------------------------------------------------------------
# The writer
# ---------------------------------------------------------------------------------------------------------------

class RolloutLogger:
    """Write one rollout (one episode, grid or MuJoCo) to an MCAP file; see the module docstring for its topics.

    Args:
        path: the ``.mcap`` file to write (parent folders are created).
        gmap: the map flown.
        targets: this episode's target layer when it is not the map's own (random targets per episode).
        cell_size: metres per cell in the world frame; default ``gmap.cell_size`` (the MuJoCo scene's).
        altitude: height of grid-rollout positions (:meth:`cell_position`) and of subgoal/landmark markers, m.
        compression: "zstd" (default), "lz4" or "none".
        chunk_size: uncompressed bytes per chunk. Smaller chunks lose less to a crash and cost a little size.
        image_format: how camera arrays are encoded: "jpeg" (default) or "png".

    Use it as a context manager, or call :meth:`close`; static layers are written with the first step's time.
    """

    def __init__(self, path: str | Path, gmap: GridMap, *, targets: np.ndarray | None = None,
                 cell_size: float | None = None, altitude: float = DEFAULT_ALTITUDE, compression: str = "zstd",
                 chunk_size: int = DEFAULT_CHUNK_SIZE, image_format: str = "jpeg"):
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}")
        if chunk_size < 1024:
            raise ValueError(f"chunk_size must be >= 1024 bytes, got {chunk_size}")
        if image_format not in ("jpeg", "png"):
            raise ValueError(f"image_format must be 'jpeg' or 'png', got {image_format!r}")
        self.path = Path(path)
        self.gmap = gmap
        self.targets = gmap.target.copy() if targets is None else _checked_layer(targets, gmap.shape, "targets")
        self.frame = MapFrame(gmap.shape[0], gmap.shape[1], float(cell_size or gmap.cell_size))
        self.altitude = float(altitude)
        self.image_format = image_format
        self.counts: dict[str, int] = {}
        self.steps = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 -- owned and closed by close()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression])
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._written = 0
        self._last_t: int | None = None
        self._static_done = False
        self._last_uncovered: np.ndarray | None = None
        self._plan: tuple[Cell | None, tuple[Cell, ...]] = (None, ())
        self._episodes = 0
        self._closed = False
        self._writer.start(profile="", library=f"hrgl-bench {__version__}")
        self._writer.add_metadata(STATIC_METADATA, {
            "map": gmap.name, "rows": str(gmap.shape[0]), "cols": str(gmap.shape[1]),
            "cell_size": f"{self.frame.cell_size:g}", "altitude": f"{self.altitude:g}",
            "world_frame": "MapFrame: origin at the map centre, x east = +col, y north = -row, z up"})
        self._sync()

    # -- context manager -----------------------------------------------------------------------------------------
    def __enter__(self) -> RolloutLogger:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(error=None if exc is None else f"{exc_type.__name__}: {exc}")

    # -- geometry ------------------------------------------------------------------------------------------------
    def cell_position(self, row: int, col: int, altitude: float | None = None) -> tuple[float, float, float]:
        """World position of the centre of cell ``(row, col)`` at ``altitude`` (default: the logger's)."""
        x, y = self.frame.cell_to_xy(row, col)
        return x, y, self.altitude if altitude is None else float(altitude)

    # -- writing -------------------------------------------------------------------------------------------------
    def log_step(self, t_ns: int, position: Sequence[float] | np.ndarray,
                 orientation: float | Sequence[float] | np.ndarray = 0.0, action: Any = None,
                 metrics: Mapping[str, Any] | None = None, *, action_label: str = "",
                 uncovered: np.ndarray | None = None, subgoal_cell: Cell | None = None,
                 landmarks_cells: Sequence[Cell] | None = None, image: np.ndarray | bytes | None = None) -> None:
        """Log one step at time ``t_ns`` (non-decreasing nanoseconds).

        ``position`` is the world ``(x, y, z)`` (see :meth:`cell_position` for grid cells); ``orientation`` a yaw
        in radians or a ``(w, x, y, z)`` quaternion. ``action`` is a discrete index, a vector or a mapping (None:
        no ``/action`` message); ``action_label`` names a discrete action. ``uncovered`` is the ``(H, W)`` bool
        layer of remaining targets, logged when it changed. ``subgoal_cell`` and ``landmarks_cells`` are grid
        cells, logged to ``/plan`` when they changed. ``image`` is an ``(H, W, 3)`` uint8 frame or encoded bytes.
        """
        t_ns = self.log_pose(t_ns, position, orientation)
        if action is not None:
            self._add(TOPIC_ACTION, fs.ACTION, t_ns, action_message(t_ns, self.steps, action, action_label))
        if metrics is not None:
            self._add(TOPIC_METRICS, fs.METRICS, t_ns,
                      {"timestamp": stamp(t_ns), "step": self.steps, **to_json_value(dict(metrics))})
        if uncovered is not None:
            self._log_coverage(t_ns, _checked_layer(uncovered, self.gmap.shape, "uncovered"))
        self._log_plan(t_ns, subgoal_cell, landmarks_cells)
        if image is not None:
            self._log_image(t_ns, image)
        self.steps += 1

    def log_pose(self, t_ns: int, position: Sequence[float] | np.ndarray,
                 orientation: float | Sequence[float] | np.ndarray = 0.0) -> int:
        """Log the vehicle's pose alone (``/tf`` and ``/uav/pose``) at time ``t_ns``, as :meth:`log_step` does: a
        flight logs these between its steps, so a player shows it moving (a step of a MuJoCo rollout lasts seconds).
        Returns the time logged."""
        self._check_open()
        t_ns = self._advance_time(t_ns)
        if not self._static_done:
            self._log_static(t_ns)
        pos = np.asarray(position, dtype=np.float64).reshape(-1)
        if pos.shape != (3,) or not np.isfinite(pos).all():
            raise ValueError(f"position must be 3 finite numbers (x, y, z), got {np.asarray(position).tolist()}")
        self._log_pose(t_ns, pos, quaternion_wxyz(orientation))
        return t_ns

    def log_image(self, t_ns: int, image: np.ndarray | bytes) -> None:
        """Log a camera frame alone on ``/camera/image`` at time ``t_ns`` (an ``(H, W, 3)`` uint8 array or encoded
        bytes, as :meth:`log_step`'s ``image``)."""
        self._check_open()
        t_ns = self._advance_time(t_ns)
        if not self._static_done:
            self._log_static(t_ns)
        self._log_image(t_ns, image)

    def _log_image(self, t_ns: int, image: np.ndarray | bytes) -> None:
        data, kind = encode_image(image, self.image_format)
        self._add(TOPIC_IMAGE, fs.COMPRESSED_IMAGE, t_ns,
                  {"timestamp": stamp(t_ns), "frame_id": UAV_FRAME, "data": b64(data), "format": kind})

    def log_episode_summary(self, metrics: Mapping[str, Any], t_ns: int | None = None) -> None:
        """Log an episode's final metrics on ``/episode/summary`` (at the last step's time by default)."""
        self._check_open()
        t = self._advance_time((self._last_t or 0) if t_ns is None else t_ns)
        if not self._static_done:
            self._log_static(t)
        self._add(TOPIC_SUMMARY, fs.EPISODE_SUMMARY, t,
                  {"timestamp": stamp(t), "episode": self._episodes, "metrics": to_json_value(dict(metrics))})
        self._episodes += 1

    def close(self, error: str | None = None) -> None:
        """Finish the file (summary section and index). ``error`` marks the rollout aborted. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            if not self._static_done:
                self._log_static(self._last_t or 0)
            status = {"status": "complete" if error is None else "aborted", "steps": str(self.steps),
                      "episodes": str(self._episodes)}
            if error is not None:
                status["error"] = error
            self._writer.add_metadata(ROLLOUT_METADATA, status)
            self._writer.finish()
        finally:
            self._file.close()

    # -- internals -----------------------------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"{self.path}: the rollout logger is closed")

    def _advance_time(self, t_ns: int) -> int:
        t = int(t_ns)
        if t < 0:
            raise ValueError(f"timestamps must be >= 0 ns, got {t}")
        if self._last_t is not None and t < self._last_t:
            raise ValueError(f"timestamps must not decrease: {t} ns after {self._last_t} ns")
        self._last_t = t
        return t

    def _channel(self, topic: str, schema_name: str) -> int:
        channel = self._channel_ids.get(topic)
        if channel is None:
            schema = self._schema_ids.get(schema_name)
            if schema is None:
                schema = self._writer.register_schema(schema_name, "jsonschema", fs.schema_bytes(schema_name))
                self._schema_ids[schema_name] = schema
            channel = self._writer.register_channel(topic, "json", schema)
            self._channel_ids[topic] = channel
        return channel

    def _add(self, topic: str, schema_name: str, t_ns: int, message: Json) -> None:
        data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode("utf-8")
        self._writer.add_message(self._channel(topic, schema_name), log_time=t_ns, data=data, publish_time=t_ns)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self._sync()

    def _sync(self) -> None:
        # The writer emits a chunk only when it fills; pushing it to the OS right away is what makes a killed
        # process leave every finished chunk on disk. A flush with nothing new is skipped.
        position = self._file.tell()
        if position != self._written:
            self._file.flush()
            self._written = position

    def _log_pose(self, t_ns: int, pos: np.ndarray, q: np.ndarray) -> None:
        self._add(TOPIC_TF, fs.FRAME_TRANSFORM, t_ns, {
            "timestamp": stamp(t_ns), "parent_frame_id": WORLD_FRAME, "child_frame_id": UAV_FRAME,
            "translation": vec3(*pos), "rotation": quat_json(q)})
        self._add(TOPIC_POSE, fs.POSE_IN_FRAME, t_ns,
                  {"timestamp": stamp(t_ns), "frame_id": WORLD_FRAME, "pose": pose_json(pos, q)})

    def _log_static(self, t_ns: int) -> None:
        self._static_done = True
        self._add(TOPIC_MAP, fs.GRID, t_ns, grid_message(t_ns, self.frame, 0.0, STATIC_FIELDS,
                                                         static_layers_bytes(self.gmap, self.targets),
                                                         STATIC_CELL_STRIDE))
        self._add(TOPIC_OBSTACLES, fs.SCENE_UPDATE, t_ns,
                  {"deletions": [], "entities": [scene_entity("obstacles", t_ns, cubes=self._obstacle_cubes())]})
        self._add(TOPIC_NFZ, fs.SCENE_UPDATE, t_ns,
                  {"deletions": [], "entities": [scene_entity("nfz", t_ns, cubes=self._nfz_cubes())]})
        body = cube((0.0, 0.0, 0.0), (0.6, 0.6, 0.15), _UAV_RGBA)
        self._add(TOPIC_BODY, fs.SCENE_UPDATE, t_ns, {"deletions": [], "entities": [
            scene_entity("uav", t_ns, UAV_FRAME, frame_locked=True, cubes=[body])]})

    def _rect_cubes(self, mask: np.ndarray, heights: np.ndarray, min_height: float, colour) -> list[Json]:
        cubes = []
        cs = self.frame.cell_size
        for rect in merge_obstacle_rectangles(mask, heights):
            x0, y0 = self.frame.cell_to_xy(rect.row, rect.col)
            x1, y1 = self.frame.cell_to_xy(rect.row + rect.n_rows - 1, rect.col + rect.n_cols - 1)
            height = max(rect.height, min_height)
            cubes.append(cube(((x0 + x1) / 2, (y0 + y1) / 2, height / 2),
                              (rect.n_cols * cs, rect.n_rows * cs, height), colour))
        return cubes

    def _obstacle_cubes(self) -> list[Json]:
        gmap = self.gmap
        return self._rect_cubes(gmap.obstacle, gmap.heights, _SCENE_DEFAULTS.min_obstacle_height,
                                _SCENE_DEFAULTS.obstacle_rgba)

    def _nfz_cubes(self) -> list[Json]:
        gmap = self.gmap
        height = np.full(gmap.shape, nfz_volume_height(gmap), dtype=np.float32)
        # Foxglove draws the NFZ a little more opaque than MuJoCo: its default lighting washes out low alpha.
        r, g, b, _ = _SCENE_DEFAULTS.nfz_rgba
        return self._rect_cubes(gmap.nfz, height, 1.0, (r, g, b, 0.3))

    def _log_coverage(self, t_ns: int, uncovered: np.ndarray) -> None:
        if self._last_uncovered is not None and np.array_equal(uncovered, self._last_uncovered):
            return
        self._last_uncovered = uncovered.copy()
        self._add(TOPIC_COVERAGE, fs.GRID, t_ns, grid_message(t_ns, self.frame, COVERAGE_Z, COVERAGE_FIELDS,
                                                              coverage_bytes(self.targets, uncovered), 1))

    def _log_plan(self, t_ns: int, subgoal: Cell | None, landmarks: Sequence[Cell] | None) -> None:
        goal = None if subgoal is None else (int(subgoal[0]), int(subgoal[1]))
        marks = tuple((int(r), int(c)) for r, c in (landmarks or ()))
        if (goal, marks) == self._plan:
            return
        self._plan = (goal, marks)
        entities, deletions = [], []
        if goal is None:
            deletions.append({"timestamp": stamp(t_ns), "type": fs.DELETION_TYPES["MATCHING_ID"], "id": "subgoal"})
        else:
            entities.append(self._subgoal_entity(t_ns, goal))
        if not marks:
            deletions.append({"timestamp": stamp(t_ns), "type": fs.DELETION_TYPES["MATCHING_ID"],
                              "id": "landmarks"})
        else:
            entities.append(self._landmarks_entity(t_ns, marks))
        self._add(TOPIC_PLAN, fs.SCENE_UPDATE, t_ns, {"deletions": deletions, "entities": entities})

    def _subgoal_entity(self, t_ns: int, cell: Cell) -> Json:
        x, y, z = self.cell_position(*cell)
        d = 0.5 * self.frame.cell_size
        sphere = {"pose": pose_json((x, y, z)), "size": vec3(d, d, d), "color": rgba(_SUBGOAL_RGBA)}
        label = text((x, y, z + d), f"subgoal {cell[0]},{cell[1]}")
        return scene_entity("subgoal", t_ns, spheres=[sphere], texts=[label])

    def _landmarks_entity(self, t_ns: int, cells: tuple[Cell, ...]) -> Json:
        d = 0.35 * self.frame.cell_size
        cubes, labels = [], []
        for i, cell in enumerate(cells):
            x, y, z = self.cell_position(*cell)
            cubes.append(cube((x, y, z), (d, d, d), _LANDMARK_RGBA))
            labels.append(text((x, y, z + d), f"L{i}", 12.0))
        return scene_entity("landmarks", t_ns, cubes=cubes, texts=labels)


def _checked_layer(layer: np.ndarray, shape: tuple[int, int], what: str) -> np.ndarray:
    arr = np.asarray(layer, dtype=bool)
    if arr.shape != shape:
        raise ValueError(f"{what} has shape {arr.shape}, the map {shape}")
    return arr


# ---------------------------------------------------------------------------------------------------------------
# Grid rollouts
# ---------------------------------------------------------------------------------------------------------------

@dataclass
class GridStep:
    """One step of a grid rollout (step 0 is the state after reset, before any action).

    ``action`` is the index taken to reach this state (None at step 0), ``trajectory`` the cells visited so far
    in this episode (this cell included), ``uncovered`` and ``targets`` the episode's ``(H, W)`` layers (copies),
    ``metrics`` the core's running metrics of the env. ``core`` and ``env`` let an ``overlay_fn`` look further.
    """

    episode: int
    step: int
    t_ns: int
    cell: Cell
    action: int | None
    action_label: str
    reward: float
    done: bool
    uncovered: np.ndarray
    targets: np.ndarray
    metrics: dict[str, Any]
    trajectory: list[Cell]
    core: Any
    env: int


OverlayFn = Callable[[GridStep], Mapping[str, Any]]


def grid_core_for(core_or_map: Any, seed: int = 0):
    """A one-env :class:`~hrgl_bench.envs.grid.core.GridCore` for a map name (default task config), or the core
    given."""
    if isinstance(core_or_map, GridCore):
        return core_or_map
    if not isinstance(core_or_map, str | Path):
        raise TypeError(f"expected a GridCore or a map name/path, got {type(core_or_map).__name__}")
    return GridCore(task_config_for_map(str(core_or_map)), 1, seed=seed)


def iter_grid_steps(policy, core, episodes: int = 1, *, env: int = 0,
                    step_seconds: float = 1.0) -> Iterator[GridStep]:
    """Play ``episodes`` greedy episodes of ``policy`` in env ``env`` of ``core`` and yield every step.

    Only that env plays; any other env of the core stays idle (its episode is ended). Time runs at
    ``step_seconds`` per step from 0 in each episode. The episodes are :func:`hrgl_bench.rollout.rollout`'s,
    the loop every evaluation runs.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not 0 <= env < core.num_envs:
        raise ValueError(f"env {env} is not one of the core's {core.num_envs} envs")
    step_ns = int(round(step_seconds * 1e9))
    quota = np.zeros(core.num_envs, dtype=np.int64)
    quota[env] = episodes
    episode, step, trajectory = -1, 0, []
    for event in rollout(policy, core, quota):
        if isinstance(event, Began):
            episode, step, trajectory = episode + 1, 0, [core.cell_of(env)]
            yield _grid_step(core, env, episode, 0, 0, None, 0.0, trajectory)
            continue
        step += 1
        trajectory.append(core.cell_of(env))
        yield _grid_step(core, env, episode, step, step * step_ns, int(event.actions[env]),
                         float(event.result.reward[env]), trajectory)


def _grid_step(core, env: int, episode: int, step: int, t_ns: int, action: int | None, reward: float,
               trajectory: list[Cell]) -> GridStep:
    label = "" if action is None else core.actions[action].name
    return GridStep(episode=episode, step=step, t_ns=t_ns, cell=core.cell_of(env), action=action,
                    action_label=label, reward=reward, done=bool(core.done[env]),
                    uncovered=core.coverage.uncovered_map(env), targets=core.coverage.target_map(env),
                    metrics=core.metrics_of(env), trajectory=list(trajectory), core=core, env=env)


def heading_of(trajectory: Sequence[Cell], previous: float = 0.0) -> float:
    """Yaw (radians, 0 = east, counter-clockwise) of the last move of a cell path; ``previous`` if it hovered."""
    if len(trajectory) < 2:
        return previous
    (r0, c0), (r1, c1) = trajectory[-2], trajectory[-1]
    if (r0, c0) == (r1, c1):
        return previous
    # North is row - 1 and +y in the world frame, hence the sign flip on the row step.
    return math.atan2(-(r1 - r0), c1 - c0)


def episode_paths(path: str | Path, episodes: int) -> list[Path]:
    """One file per episode: ``path`` itself for a single episode, else ``<stem>_ep<i>.mcap`` beside it."""
    path = Path(path)
    if episodes == 1:
        return [path]
    return [path.with_name(f"{path.stem}_ep{i:03d}{path.suffix or '.mcap'}") for i in range(episodes)]


def log_grid_rollout(policy, core_or_map: Any, path: str | Path, *, episodes: int = 1, seed: int = 0,
                     overlay_fn: OverlayFn | None = None, step_seconds: float = 1.0,
                     altitude: float = DEFAULT_ALTITUDE, **logger_options: Any) -> list[Path]:
    """Log ``episodes`` grid episodes of ``policy`` to MCAP, one file per episode (see :func:`episode_paths`).

    ``overlay_fn(step) -> {"subgoal_cell": (r, c) | None, "landmarks": [(r, c), ...]}`` supplies what the policy
    plans, since policies keep it in their own state (e.g. a closure over a hierarchical agent reading its current
    subgoal for env 0). Returns the paths written.
    """
    core = grid_core_for(core_or_map, seed)
    paths = episode_paths(path, episodes)
    loggers: list[RolloutLogger] = []
    yaw = 0.0
    try:
        for step in iter_grid_steps(policy, core, episodes, step_seconds=step_seconds):
            if step.step == 0:
                if loggers:
                    loggers[-1].close()
                loggers.append(RolloutLogger(paths[step.episode], core.map, targets=step.targets,
                                             altitude=altitude, **logger_options))
                yaw = 0.0
            logger = loggers[-1]
            yaw = heading_of(step.trajectory, yaw)
            overlay = dict(overlay_fn(step)) if overlay_fn is not None else {}
            logger.log_step(step.t_ns, logger.cell_position(*step.cell), yaw, step.action, step.metrics,
                            action_label=step.action_label, uncovered=step.uncovered,
                            subgoal_cell=overlay.get("subgoal_cell"), landmarks_cells=overlay.get("landmarks"))
            if step.done:
                logger.log_episode_summary(step.metrics)
    except BaseException as exc:
        if loggers:
            loggers[-1].close(error=f"{type(exc).__name__}: {exc}")
        raise
    if loggers:
        loggers[-1].close()
    return paths
