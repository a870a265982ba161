"""The pieces of a rollout MCAP file: its topics, frames and metadata names, and the Foxglove JSON messages
the writer (:mod:`hrgl_bench.media.mcap_log`) builds from them; the reader (:mod:`hrgl_bench.media.mcap_read`)
reads the same names."""


from __future__ import annotations

import base64
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from PIL import Image

from hrgl_bench.envs.quadrotor.scene import MapFrame
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.media import foxglove_schemas as fs

TOPIC_TF = "/tf"
TOPIC_POSE = "/uav/pose"
TOPIC_BODY = "/uav/body"
TOPIC_MAP = "/map/layers"
TOPIC_COVERAGE = "/map/coverage"
TOPIC_OBSTACLES = "/map/obstacles"
TOPIC_NFZ = "/map/nfz"
TOPIC_PLAN = "/plan"
TOPIC_ACTION = "/action"
TOPIC_METRICS = "/metrics"
TOPIC_IMAGE = "/camera/image"
TOPIC_SUMMARY = "/episode/summary"

WORLD_FRAME = "world"
UAV_FRAME = "uav"
ROLLOUT_METADATA = "rollout"
STATIC_METADATA = "hrgl_bench"

COVERAGE_NONE, COVERAGE_COVERED, COVERAGE_UNCOVERED = 0, 1, 2
_LABEL_RGBA = (1.0, 1.0, 1.0, 1.0)
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_JPEG_MAGIC = b"\xff\xd8"

Cell = tuple[int, int]
Json = dict[str, Any]


# ---------------------------------------------------------------------------------------------------------------
# Message pieces
# ---------------------------------------------------------------------------------------------------------------

def stamp(t_ns: int) -> Json:
    """Foxglove's JSON time: ``{"sec", "nsec"}``."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def vec3(x: float, y: float, z: float) -> Json:
    return {"x": float(x), "y": float(y), "z": float(z)}


def rgba(colour: Sequence[float]) -> Json:
    r, g, b, a = (float(v) for v in colour)
    return {"r": r, "g": g, "b": b, "a": a}


def quaternion_wxyz(orientation: float | Sequence[float] | np.ndarray) -> np.ndarray:
    """A unit quaternion ``(w, x, y, z)`` from a yaw angle (radians, about +z) or a quaternion in MuJoCo's
    ``(w, x, y, z)`` order (normalised here)."""
    arr = np.asarray(orientation, dtype=np.float64)
    if arr.ndim == 0:
        half = 0.5 * float(arr)
        return np.array([math.cos(half), 0.0, 0.0, math.sin(half)])
    if arr.shape != (4,):
        raise ValueError(f"orientation must be a yaw (scalar) or a (w, x, y, z) quaternion, got shape {arr.shape}")
    norm = float(np.linalg.norm(arr))
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion {arr.tolist()} has no direction (norm {norm})")
    return arr / norm


def quat_json(q_wxyz: np.ndarray) -> Json:
    w, x, y, z = (float(v) for v in q_wxyz)
    return {"x": x, "y": y, "z": z, "w": w}


def pose_json(position: Sequence[float], q_wxyz: np.ndarray | None = None) -> Json:
    q = np.array([1.0, 0.0, 0.0, 0.0]) if q_wxyz is None else q_wxyz
    return {"position": vec3(*position), "orientation": quat_json(q)}


def to_json_value(value: Any) -> Any:
    """Plain JSON of numpy scalars, arrays, mappings and sequences. Non-finite floats become ``null`` because JSON
    has no NaN and Foxglove's parser rejects the ``NaN`` token ``json.dumps`` would write."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(float(value)) else None
    if isinstance(value, str) or value is None:
        return value
    if isinstance(value, Mapping):
        return {str(k): to_json_value(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return [to_json_value(v) for v in value.tolist()]
    if isinstance(value, Sequence):
        return [to_json_value(v) for v in value]
    raise TypeError(f"cannot log a value of type {type(value).__name__} as JSON: {value!r}")


def scene_entity(entity_id: str, t_ns: int, frame_id: str = WORLD_FRAME, *, frame_locked: bool = False,
                 **primitives: list[Json]) -> Json:
    """A ``foxglove.SceneEntity``; every primitive list is present (empty unless given) because Foxglove's 3D
    panel iterates all of them."""
    entity: Json = {"timestamp": stamp(t_ns), "frame_id": frame_id, "id": entity_id, "lifetime": stamp(0),
                    "frame_locked": frame_locked, "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        entity[kind] = primitives.pop(kind, [])
    if primitives:
        raise ValueError(f"unknown scene primitive kinds: {sorted(primitives)}")
    return entity


def cube(centre: Sequence[float], size: Sequence[float], colour: Sequence[float]) -> Json:
    return {"pose": pose_json(centre), "size": vec3(*size), "color": rgba(colour)}


def text(position: Sequence[float], label: str, font_size: float = 14.0) -> Json:
    return {"pose": pose_json(position), "billboard": True, "font_size": font_size, "scale_invariant": True,
            "color": rgba(_LABEL_RGBA), "text": label}


def grid_message(t_ns: int, frame: MapFrame, z: float, fields: list[tuple[str, int]], data: bytes,
                 cell_stride: int) -> Json:
    """A ``foxglove.Grid`` over the whole map. ``data`` must hold the map's rows bottom (south) row first, since
    grid row i lies at y = i * cell_size from the corner; ``fields`` are (name, NumericType) in cell order."""
    half_x, half_y = frame.half_extent
    offsets = _field_offsets([kind for _, kind in fields])
    return {
        "timestamp": stamp(t_ns), "frame_id": WORLD_FRAME,
        "pose": pose_json((-half_x, -half_y, z)),
        "column_count": frame.n_cols,
        "cell_size": {"x": frame.cell_size, "y": frame.cell_size},
        "row_stride": cell_stride * frame.n_cols, "cell_stride": cell_stride,
        "fields": [{"name": name, "offset": off, "type": kind}
                   for (name, kind), off in zip(fields, offsets, strict=True)],
        "data": b64(data),
    }


_NUMERIC_SIZE = {fs.NUMERIC_TYPES["UINT8"]: 1, fs.NUMERIC_TYPES["FLOAT32"]: 4}


def _field_offsets(kinds: list[int]) -> list[int]:
    offsets, at = [], 0
    for kind in kinds:
        offsets.append(at)
        at += _NUMERIC_SIZE[kind]
    return offsets


def static_layers_bytes(gmap: GridMap, targets: np.ndarray) -> bytes:
    """Cells of the ``/map/layers`` grid, south row first: four uint8 flags then the float32 height."""
    cell = np.dtype([("obstacle", "u1"), ("nfz", "u1"), ("landing", "u1"), ("target", "u1"), ("height", "<f4")])
    out = np.zeros(gmap.shape, dtype=cell)
    out["obstacle"], out["nfz"], out["landing"] = gmap.obstacle, gmap.nfz, gmap.landing
    out["target"], out["height"] = targets, gmap.heights
    return out[::-1].tobytes()


STATIC_FIELDS = [("obstacle", fs.NUMERIC_TYPES["UINT8"]), ("nfz", fs.NUMERIC_TYPES["UINT8"]),
                 ("landing", fs.NUMERIC_TYPES["UINT8"]), ("target", fs.NUMERIC_TYPES["UINT8"]),
                 ("height", fs.NUMERIC_TYPES["FLOAT32"])]
COVERAGE_FIELDS = [("coverage", fs.NUMERIC_TYPES["UINT8"])]
STATIC_CELL_STRIDE = 8


def coverage_bytes(targets: np.ndarray, uncovered: np.ndarray) -> bytes:
    """Cells of the ``/map/coverage`` grid, south row first (see the module table for the values)."""
    layer = np.where(targets, COVERAGE_COVERED, COVERAGE_NONE).astype(np.uint8)
    layer[targets & uncovered] = COVERAGE_UNCOVERED
    return layer[::-1].tobytes()


def nfz_volume_height(gmap: GridMap) -> float:
    """Height of the NFZ volumes: the MuJoCo scene's default rule (1.25 x the tallest building, at least 30 m), so
    the two views of a map agree."""
    tallest = float(gmap.heights[gmap.obstacle].max()) if gmap.obstacle.any() else 0.0
    return max(30.0, 1.25 * tallest)


def encode_image(image: np.ndarray | bytes, image_format: str) -> tuple[bytes, str]:
    """Compressed bytes and their format name: encoded bytes pass through (format read from the magic number),
    an ``(H, W, 3)`` uint8 array is encoded as ``image_format`` ("jpeg" or "png")."""
    if isinstance(image, bytes | bytearray):
        data = bytes(image)
        if data.startswith(_PNG_MAGIC):
            return data, "png"
        if data.startswith(_JPEG_MAGIC):
            return data, "jpeg"
        raise ValueError("image bytes are neither PNG nor JPEG (unknown magic number)")
    arr = np.asarray(image)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got {arr.dtype} {arr.shape}")
    buf = io.BytesIO()
    if image_format == "jpeg":
        Image.fromarray(arr).save(buf, format="JPEG", quality=85)
    elif image_format == "png":
        Image.fromarray(arr).save(buf, format="PNG")
    else:
        raise ValueError(f"image_format must be 'jpeg' or 'png', got {image_format!r}")
    return buf.getvalue(), image_format


def action_message(t_ns: int, step: int, action: Any, label: str) -> Json:
    """``/action``: ``value`` holds the action as numbers; a mapping action also adds its own keys."""
    msg: Json = {"timestamp": stamp(t_ns), "step": step, "value": [], "label": label}
    if isinstance(action, Mapping):
        extra = to_json_value(action)
        msg.update({k: v for k, v in extra.items() if k not in ("timestamp", "step")})
    else:
        flat = np.atleast_1d(np.asarray(action, dtype=np.float64)).ravel()
        msg["value"] = to_json_value(flat)
    return msg
