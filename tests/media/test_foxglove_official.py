"""Every Foxglove message a rollout log writes validates against Foxglove's official JSON schemas, kept as test
data in ``tests/data/foxglove/`` (see its README for where they came from and their licence), and the schemas the
logger registers are those same documents: a hand-edited or stale copy in the package fails here."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema  # a declared dev dependency: the test fails, never skips, without it
import numpy as np
import pytest

from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.maps.loader import load_map
from hrgl_bench.media import foxglove_schemas as fs
from hrgl_bench.media.mcap_log import RolloutLogger, log_grid_rollout
from hrgl_bench.media.mcap_read import read_mcap

OFFICIAL = Path(__file__).resolve().parents[1] / "data" / "foxglove"


def official(name: str) -> dict:
    return json.loads((OFFICIAL / fs.official_file(name)).read_text(encoding="utf-8"))


def validator(schema: dict):
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    cls.check_schema(schema)
    return cls(schema)


def test_the_test_data_holds_every_schema_the_logger_uses_and_says_where_it_came_from():
    assert sorted(p.name for p in OFFICIAL.glob("*.json")) == sorted(fs.official_file(n) for n in fs.FOXGLOVE_SCHEMAS)
    readme = (OFFICIAL / "README.md").read_text(encoding="utf-8")
    assert "@foxglove/schemas" in readme and "MIT" in readme


@pytest.mark.parametrize("name", fs.FOXGLOVE_SCHEMAS)
def test_the_registered_schemas_are_foxgloves_own(name):
    assert fs.schema_document(name) == official(name)
    assert json.loads(fs.schema_bytes(name)) == official(name)
    assert official(name)["title"] == name


def test_the_official_schemas_require_their_fields():
    # The hand-written copies had no required lists: {} was a valid PoseInFrame.
    assert not validator(official(fs.POSE_IN_FRAME)).is_valid({})
    assert not validator(official(fs.SCENE_UPDATE)).is_valid({"deletions": [], "entities": [{"id": "x"}]})


def _rollout_files(tmp_path: Path) -> list[Path]:
    """A grid rollout with a changing plan (entities and their deletions), and a MuJoCo-shaped log: quaternion
    orientations, poses between steps, camera frames and a mapping action."""
    core = GridCore(task_config_for_map("urban", battery_range=(30, 30)), 1, seed=0)

    def overlay(step) -> dict:
        k = step.step // 7
        return {"subgoal_cell": None if k % 2 else (k % 18, 3), "landmarks": [] if k % 3 == 2 else [(1, 1)]}

    grid = log_grid_rollout(make_reference_policy("greedy"), core, tmp_path / "grid.mcap", overlay_fn=overlay)
    flown = tmp_path / "flown.mcap"
    frame = np.full((8, 12, 3), 90, dtype=np.uint8)
    with RolloutLogger(flown, load_map("urban")) as log:
        log.log_step(0, (0.0, 0.0, 10.0), np.array([1.0, 0.0, 0.0, 0.0]), None, {"coverage": 0.0}, image=frame)
        log.log_pose(50_000_000, (0.5, 0.0, 10.0), np.array([0.99, 0.0, 0.0, 0.1]))
        log.log_step(100_000_000, (1.0, 0.0, 10.0), 0.3, {"waypoint": [1.0, 2.0, 3.0]}, {"coverage": 0.1},
                     image=frame, subgoal_cell=(2, 3), landmarks_cells=[(4, 4)])
        log.log_episode_summary({"coverage": 0.1})
    return [*grid, flown]


def test_every_message_validates_against_the_official_schemas(tmp_path):
    validators = {name: validator(official(name)) for name in fs.FOXGLOVE_SCHEMAS}
    seen = dict.fromkeys(fs.FOXGLOVE_SCHEMAS, 0)
    for path in _rollout_files(tmp_path):
        contents = read_mcap(path)
        for name in set(contents.schemas) & set(fs.FOXGLOVE_SCHEMAS):
            assert json.loads(contents.schemas[name]) == official(name), f"{path.name}: {name}"
        for message in contents.messages:
            if message.schema in validators:
                errors = sorted(validators[message.schema].iter_errors(message.data), key=str)
                assert not errors, f"{path.name} {message.topic} ({message.schema}): {errors[0].message} at " \
                                   f"{list(errors[0].absolute_path)}"
                seen[message.schema] += 1
    assert all(seen.values()), seen  # every official schema was exercised
