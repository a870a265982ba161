"""JSON Schema documents of the Foxglove messages the rollout logs use, plus this project's own messages.

The Foxglove schemas follow the published message definitions (``foxglove.FrameTransform``,
``foxglove.PoseInFrame``, ``foxglove.Grid``, ``foxglove.SceneUpdate``, ``foxglove.CompressedImage``) field for
field, in the form Foxglove reads for the ``jsonschema`` encoding:

* timestamps are ``{"sec", "nsec"}`` objects;
* byte fields are strings with ``"contentEncoding": "base64"``, which tells Foxglove to decode them;
* enums are integers whose ``oneOf`` lists the named constants.

Every document is a JSON Schema (draft 2020-12) object schema with ``title`` equal to the schema name, which is
also the name the logger registers it under. :func:`schema_bytes` gives the UTF-8 JSON to register.
"""

from __future__ import annotations

import json
from typing import Any

Schema = dict[str, Any]

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"

FRAME_TRANSFORM = "foxglove.FrameTransform"
POSE_IN_FRAME = "foxglove.PoseInFrame"
GRID = "foxglove.Grid"
SCENE_UPDATE = "foxglove.SceneUpdate"
COMPRESSED_IMAGE = "foxglove.CompressedImage"
ACTION = "hrgl_bench.Action"
METRICS = "hrgl_bench.Metrics"
EPISODE_SUMMARY = "hrgl_bench.EpisodeSummary"

# foxglove.NumericType, the element type of a Grid field.
NUMERIC_TYPES = {"UNKNOWN": 0, "UINT8": 1, "INT8": 2, "UINT16": 3, "INT16": 4, "UINT32": 5, "INT32": 6,
                 "FLOAT32": 7, "FLOAT64": 8}
LINE_TYPES = {"LINE_STRIP": 0, "LINE_LOOP": 1, "LINE_LIST": 2}
DELETION_TYPES = {"MATCHING_ID": 0, "ALL": 1}


def _number(description: str) -> Schema:
    return {"type": "number", "description": description}


def _integer(description: str, minimum: int | None = 0) -> Schema:
    out: Schema = {"type": "integer", "description": description}
    if minimum is not None:
        out["minimum"] = minimum
    return out


def _string(description: str) -> Schema:
    return {"type": "string", "description": description}


def _boolean(description: str) -> Schema:
    return {"type": "boolean", "description": description}


def _bytes(description: str) -> Schema:
    return {"type": "string", "contentEncoding": "base64", "description": description}


def _enum(description: str, values: dict[str, int]) -> Schema:
    return {"type": "integer", "description": description,
            "oneOf": [{"title": name, "const": value} for name, value in values.items()]}


def _array(items: Schema, description: str) -> Schema:
    return {"type": "array", "items": items, "description": description}


def _object(title: str, description: str, properties: dict[str, Schema]) -> Schema:
    return {"title": title, "description": description, "type": "object", "properties": properties}


def _xyz(title: str, description: str) -> Schema:
    return _object(title, description, {axis: _number(f"{axis} coordinate") for axis in "xyz"})


def time_schema(description: str = "Timestamp of the message") -> Schema:
    return _object("time", description, {"sec": _integer("Seconds"), "nsec": _integer("Nanoseconds, < 1e9")})


def duration_schema(description: str) -> Schema:
    return _object("duration", description, {"sec": _integer("Seconds", None), "nsec": _integer("Nanoseconds")})


def vector3_schema(description: str) -> Schema:
    return _xyz("foxglove.Vector3", description)


def point3_schema(description: str) -> Schema:
    return _xyz("foxglove.Point3", description)


def quaternion_schema(description: str) -> Schema:
    return _object("foxglove.Quaternion", description, {axis: _number(f"{axis} component") for axis in "xyzw"})


def pose_schema(description: str) -> Schema:
    return _object("foxglove.Pose", description, {
        "position": vector3_schema("Point denoting position in 3D space"),
        "orientation": quaternion_schema("Quaternion denoting orientation in 3D space"),
    })


def color_schema(description: str) -> Schema:
    return _object("foxglove.Color", description, {c: _number(f"{c} channel in [0, 1]") for c in "rgba"})


def frame_transform_schema() -> Schema:
    return _object(FRAME_TRANSFORM, "A transform between two reference frames in 3D space", {
        "timestamp": time_schema("Timestamp of transform"),
        "parent_frame_id": _string("Name of the parent frame"),
        "child_frame_id": _string("Name of the child frame"),
        "translation": vector3_schema("Translation component of the transform"),
        "rotation": quaternion_schema("Rotation component of the transform"),
    })


def pose_in_frame_schema() -> Schema:
    return _object(POSE_IN_FRAME, "A timestamped pose for an object or reference frame in 3D space", {
        "timestamp": time_schema("Timestamp of pose"),
        "frame_id": _string("Frame of reference for pose position and orientation"),
        "pose": pose_schema("Pose in 3D space"),
    })


def packed_element_field_schema() -> Schema:
    return _object("foxglove.PackedElementField", "A field present within each element in a byte array", {
        "name": _string("Name of the field"),
        "offset": _integer("Byte offset from start of data buffer"),
        "type": _enum("Type of data in the field", NUMERIC_TYPES),
    })


def grid_schema() -> Schema:
    return _object(GRID, "A 2D grid of data", {
        "timestamp": time_schema("Timestamp of grid"),
        "frame_id": _string("Frame of reference"),
        "pose": pose_schema("Origin of grid's corner relative to frame of reference; the grid lies in the "
                            "x-y plane relative to this origin"),
        "column_count": _integer("Number of grid columns"),
        "cell_size": _object("foxglove.Vector2", "Size of single grid cell along x and y axes, relative to pose",
                             {"x": _number("x size"), "y": _number("y size")}),
        "row_stride": _integer("Number of bytes between rows in data"),
        "cell_stride": _integer("Number of bytes between cells within a row in data"),
        "fields": _array(packed_element_field_schema(),
                         "Fields in data. red, green, blue and alpha are optional for customising colour"),
        "data": _bytes("Grid cell data, interpreted using fields, in row-major (y-major) order"),
    })


def _primitive(title: str, description: str, extra: dict[str, Schema]) -> Schema:
    return _object(title, description, {"pose": pose_schema("Position of the centre and orientation"), **extra})


def arrow_schema() -> Schema:
    return _primitive("foxglove.ArrowPrimitive", "A primitive representing an arrow", {
        "shaft_length": _number("Length of the arrow shaft"),
        "shaft_diameter": _number("Diameter of the arrow shaft"),
        "head_length": _number("Length of the arrow head"),
        "head_diameter": _number("Diameter of the arrow head"),
        "color": color_schema("Color of the arrow"),
    })


def cube_schema() -> Schema:
    return _primitive("foxglove.CubePrimitive", "A primitive representing a cube or rectangular prism", {
        "size": vector3_schema("Size of the cube along each axis"),
        "color": color_schema("Color of the cube"),
    })


def sphere_schema() -> Schema:
    return _primitive("foxglove.SpherePrimitive", "A primitive representing a sphere or ellipsoid", {
        "size": vector3_schema("Size (diameter) of the sphere along each axis"),
        "color": color_schema("Color of the sphere"),
    })


def cylinder_schema() -> Schema:
    return _primitive("foxglove.CylinderPrimitive", "A primitive representing a cylinder, elliptic cylinder, "
                      "or truncated cone", {
                          "size": vector3_schema("Size of the cylinder's bounding box"),
                          "bottom_scale": _number("0-1, ratio of the bottom diameter to size.x/size.y"),
                          "top_scale": _number("0-1, ratio of the top diameter to size.x/size.y"),
                          "color": color_schema("Color of the cylinder"),
                      })


def line_schema() -> Schema:
    return _primitive("foxglove.LinePrimitive", "A primitive representing a series of points connected by "
                      "lines", {
                          "type": _enum("Drawing primitive to use for lines", LINE_TYPES),
                          "thickness": _number("Width of the line"),
                          "scale_invariant": _boolean("Thickness in pixels rather than scene units"),
                          "points": _array(point3_schema("A point"), "Points along the line"),
                          "color": color_schema("Solid color to use for the whole line"),
                          "colors": _array(color_schema("A color"), "Per-point colors"),
                          "indices": _array(_integer("Index into points"), "Indices into the points and colors"),
                      })


def triangle_list_schema() -> Schema:
    return _primitive("foxglove.TriangleListPrimitive", "A primitive representing a set of triangles", {
        "points": _array(point3_schema("A vertex"), "Vertices, three per triangle unless indices are given"),
        "color": color_schema("Solid color to use for the whole shape"),
        "colors": _array(color_schema("A color"), "Per-vertex colors"),
        "indices": _array(_integer("Index into points"), "Indices into the points and colors"),
    })


def text_schema() -> Schema:
    return _primitive("foxglove.TextPrimitive", "A primitive representing a text label", {
        "billboard": _boolean("Whether the text always faces the camera"),
        "font_size": _number("Font size (height of one line of text)"),
        "scale_invariant": _boolean("Font size in pixels rather than scene units"),
        "color": color_schema("Color of the text"),
        "text": _string("Text"),
    })


def model_schema() -> Schema:
    return _primitive("foxglove.ModelPrimitive", "A primitive representing a 3D model file", {
        "scale": vector3_schema("Scale factor to apply to the model along each axis"),
        "color": color_schema("Solid color to use for the whole model if override_color is true"),
        "override_color": _boolean("Whether to use the color instead of the model's own"),
        "url": _string("URL pointing to model file"),
        "media_type": _string("Model type as a media type"),
        "data": _bytes("Embedded model, used when url is empty"),
    })


def scene_entity_schema() -> Schema:
    return _object("foxglove.SceneEntity", "A visual element in a 3D scene", {
        "timestamp": time_schema("Timestamp of the entity"),
        "frame_id": _string("Frame of reference"),
        "id": _string("Identifier for the entity; a later entity with the same id replaces it"),
        "lifetime": duration_schema("Length of time (relative to timestamp) after which the entity is deleted; "
                                    "zero means forever"),
        "frame_locked": _boolean("Whether the entity moves with its frame when the frame's transform changes"),
        "metadata": _array(_object("foxglove.KeyValuePair", "A key with its associated value",
                                   {"key": _string("Key"), "value": _string("Value")}),
                           "Additional user-provided metadata"),
        "arrows": _array(arrow_schema(), "Arrow primitives"),
        "cubes": _array(cube_schema(), "Cube primitives"),
        "spheres": _array(sphere_schema(), "Sphere primitives"),
        "cylinders": _array(cylinder_schema(), "Cylinder primitives"),
        "lines": _array(line_schema(), "Line primitives"),
        "triangles": _array(triangle_list_schema(), "Triangle list primitives"),
        "texts": _array(text_schema(), "Text primitives"),
        "models": _array(model_schema(), "Model primitives"),
    })


def scene_update_schema() -> Schema:
    deletion = _object("foxglove.SceneEntityDeletion", "Command to remove previously published entities", {
        "timestamp": time_schema("Timestamp of the deletion; only entities older than this are deleted"),
        "type": _enum("Type of deletion action to perform", DELETION_TYPES),
        "id": _string("Identifier of the entity to delete; only with type MATCHING_ID"),
    })
    return _object(SCENE_UPDATE, "An update to the entities displayed in a 3D scene", {
        "deletions": _array(deletion, "Scene entities to delete"),
        "entities": _array(scene_entity_schema(), "Scene entities to add or replace"),
    })


def compressed_image_schema() -> Schema:
    return _object(COMPRESSED_IMAGE, "A compressed image", {
        "timestamp": time_schema("Timestamp of image"),
        "frame_id": _string("Frame of reference for the image"),
        "data": _bytes("Compressed image data"),
        "format": _string("Image format, e.g. jpeg, png, webp"),
    })


def _open_object(title: str, description: str, properties: dict[str, Schema]) -> Schema:
    # Metric and action names differ between the grid and the MuJoCo env, so extra keys are allowed.
    return {**_object(title, description, properties), "additionalProperties": True}


def action_schema() -> Schema:
    return _open_object(ACTION, "The action taken at one step; mapping actions add their keys", {
        "timestamp": time_schema("Time of the step"),
        "step": _integer("Step index within the episode"),
        "value": _array({"type": "number"}, "The action as numbers: [index] for a discrete action, the "
                        "vector for a continuous one"),
        "label": _string("Name of a discrete action (e.g. NORTH), empty otherwise"),
    })


def metrics_schema() -> Schema:
    return _open_object(METRICS, "Running episode metrics at one step; each metric is a top-level key", {
        "timestamp": time_schema("Time of the step"),
        "step": _integer("Step index within the episode"),
    })


def episode_summary_schema() -> Schema:
    return _open_object(EPISODE_SUMMARY, "Final metrics of an episode", {
        "timestamp": time_schema("Time the episode ended"),
        "episode": _integer("Episode index within this file"),
        "metrics": {"type": "object", "description": "Metric name -> value", "additionalProperties": True},
    })


SCHEMA_BUILDERS = {
    FRAME_TRANSFORM: frame_transform_schema,
    POSE_IN_FRAME: pose_in_frame_schema,
    GRID: grid_schema,
    SCENE_UPDATE: scene_update_schema,
    COMPRESSED_IMAGE: compressed_image_schema,
    ACTION: action_schema,
    METRICS: metrics_schema,
    EPISODE_SUMMARY: episode_summary_schema,
}


def schema_document(name: str) -> Schema:
    """The complete JSON Schema document registered under ``name``."""
    try:
        builder = SCHEMA_BUILDERS[name]
    except KeyError:
        raise KeyError(f"no schema named {name!r} (known: {', '.join(SCHEMA_BUILDERS)})") from None
    return {"$schema": JSON_SCHEMA_DIALECT, **builder()}


def schema_bytes(name: str) -> bytes:
    """``schema_document(name)`` as compact UTF-8 JSON, the bytes an MCAP Schema record carries."""
    return json.dumps(schema_document(name), separators=(",", ":")).encode("utf-8")
