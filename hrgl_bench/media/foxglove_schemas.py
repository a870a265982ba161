"""JSON Schema documents of the Foxglove messages the rollout logs use, plus this project's own messages.

The Foxglove schemas (``foxglove.FrameTransform``, ``foxglove.PoseInFrame``, ``foxglove.Grid``,
``foxglove.SceneUpdate``, ``foxglove.CompressedImage``) are Foxglove's own, unchanged: the JSON files in
``hrgl_bench/media/foxglove/``, taken from the npm package ``@foxglove/schemas`` 2.1.0 (generated from
github.com/foxglove/foxglove-sdk, ``schemas/jsonschema``; MIT licence, author Foxglove;
see ``foxglove/README.md``). A hand-written copy drifted from them: it had no ``required`` lists, so ``{}``
validated as a PoseInFrame. ``tests/media/test_foxglove_official.py`` validates every message a rollout writes
against the same files kept as test data, and fails when the two copies differ. In them

* timestamps are ``{"sec", "nsec"}`` objects;
* byte fields are strings with ``"contentEncoding": "base64"``, which tells Foxglove to decode them;
* enums are integers whose ``oneOf`` lists the named constants.

This project's own messages (``hrgl_bench.*``) are JSON Schema (draft 2020-12) object schemas built below, each
with ``title`` equal to the schema name, which is also the name the logger registers it under.
:func:`schema_bytes` gives the UTF-8 JSON to register.
"""

from __future__ import annotations

import json
from functools import cache
from importlib.resources import files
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

FOXGLOVE_SCHEMAS = (FRAME_TRANSFORM, POSE_IN_FRAME, GRID, SCENE_UPDATE, COMPRESSED_IMAGE)
"""The official schemas, each in ``foxglove/<Name>.json`` (the name after ``foxglove.``)."""

# foxglove.NumericType, the element type of a Grid field.
NUMERIC_TYPES = {"UNKNOWN": 0, "UINT8": 1, "INT8": 2, "UINT16": 3, "INT16": 4, "UINT32": 5, "INT32": 6,
                 "FLOAT32": 7, "FLOAT64": 8}
LINE_TYPES = {"LINE_STRIP": 0, "LINE_LOOP": 1, "LINE_LIST": 2}
DELETION_TYPES = {"MATCHING_ID": 0, "ALL": 1}


def official_file(name: str) -> str:
    """The file name of an official schema: ``foxglove.PoseInFrame`` -> ``PoseInFrame.json``."""
    return f"{name.removeprefix('foxglove.')}.json"


@cache
def official_schema_text(name: str) -> str:
    """The official schema's JSON as shipped (read once)."""
    return files("hrgl_bench.media").joinpath("foxglove", official_file(name)).read_text(encoding="utf-8")


def _integer(description: str, minimum: int | None = 0) -> Schema:
    out: Schema = {"type": "integer", "description": description}
    if minimum is not None:
        out["minimum"] = minimum
    return out


def _string(description: str) -> Schema:
    return {"type": "string", "description": description}


def _array(items: Schema, description: str) -> Schema:
    return {"type": "array", "items": items, "description": description}


def _object(title: str, description: str, properties: dict[str, Schema]) -> Schema:
    return {"title": title, "description": description, "type": "object", "properties": properties}


def time_schema(description: str = "Timestamp of the message") -> Schema:
    return _object("time", description, {"sec": _integer("Whole seconds"),
                                         "nsec": {**_integer("Nanoseconds"), "maximum": 999_999_999}})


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
    ACTION: action_schema,
    METRICS: metrics_schema,
    EPISODE_SUMMARY: episode_summary_schema,
}


SCHEMA_NAMES = (*FOXGLOVE_SCHEMAS, *SCHEMA_BUILDERS)


def schema_document(name: str) -> Schema:
    """The complete JSON Schema document registered under ``name``: Foxglove's own for ``foxglove.*``."""
    if name in FOXGLOVE_SCHEMAS:
        return json.loads(official_schema_text(name))
    try:
        builder = SCHEMA_BUILDERS[name]
    except KeyError:
        raise KeyError(f"no schema named {name!r} (known: {', '.join(SCHEMA_NAMES)})") from None
    return {"$schema": JSON_SCHEMA_DIALECT, **builder()}


def schema_bytes(name: str) -> bytes:
    """``schema_document(name)`` as compact UTF-8 JSON, the bytes an MCAP Schema record carries."""
    return json.dumps(schema_document(name), separators=(",", ":")).encode("utf-8")
