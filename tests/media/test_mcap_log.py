"""MCAP rollout logs: schemas, round trip, world frame, fault tolerance and the inspect summary."""

import base64
import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.cli import main as cli_main
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.quadrotor.scene import MapFrame
from hrgl_bench.maps.loader import load_map
from hrgl_bench.media import foxglove_schemas as fs
from hrgl_bench.media.inspect import format_summary, summarise_mcap
from hrgl_bench.media.mcap_log import RolloutLogger, iter_grid_steps, log_grid_rollout
from hrgl_bench.media.mcap_messages import (
    COVERAGE_COVERED,
    COVERAGE_NONE,
    COVERAGE_UNCOVERED,
    TOPIC_ACTION,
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
    quaternion_wxyz,
)
from hrgl_bench.media.mcap_read import McapReadError, read_mcap

BATTERY = 30
REPO = Path(__file__).resolve().parents[1]


def _core() -> GridCore:
    return GridCore(task_config_for_map("urban", battery_range=(BATTERY, BATTERY)), 1, seed=0)


def _overlay(step) -> dict:
    # A plan that changes every 10 steps, as a hierarchical agent's subgoal would.
    k = step.step // 10
    return {"subgoal_cell": (k % 18, (3 * k) % 18), "landmarks": [(1, 1), (k % 18, 5)]}


@pytest.fixture(scope="module")
def rollout(tmp_path_factory):
    """A logged greedy episode on urban, and the steps of the same (deterministic) episode replayed."""
    path = tmp_path_factory.mktemp("mcap") / "urban.mcap"
    written = log_grid_rollout(make_reference_policy("greedy"), _core(), path, overlay_fn=_overlay)
    steps = list(iter_grid_steps(make_reference_policy("greedy"), _core()))
    return written, steps


# -- schemas ---------------------------------------------------------------------------------------------------

def _check_object_schema(schema: dict, where: str) -> None:
    assert schema.get("type") == "object", where
    props = schema.get("properties")
    assert isinstance(props, dict) and props, f"{where} has no properties"
    for name, sub in props.items():
        assert isinstance(sub, dict) and "type" in sub, f"{where}.{name} has no type"
        if sub["type"] == "object" and "properties" in sub:
            _check_object_schema(sub, f"{where}.{name}")
        if sub["type"] == "array":
            items = sub["items"]
            assert isinstance(items, dict) and "type" in items, f"{where}.{name} items"
            if items["type"] == "object":
                _check_object_schema(items, f"{where}.{name}[]")


@pytest.mark.parametrize("name", list(fs.SCHEMA_BUILDERS))
def test_schemas_are_object_schemas(name):
    doc = json.loads(fs.schema_bytes(name))
    assert doc["title"] == name
    assert doc["$schema"] == fs.JSON_SCHEMA_DIALECT
    _check_object_schema(doc, name)


def test_foxglove_schemas_have_the_documented_fields():
    fields = {name: set(json.loads(fs.schema_bytes(name))["properties"]) for name in fs.SCHEMA_NAMES}
    assert fields[fs.FRAME_TRANSFORM] == {"timestamp", "parent_frame_id", "child_frame_id", "translation",
                                          "rotation"}
    assert fields[fs.POSE_IN_FRAME] == {"timestamp", "frame_id", "pose"}
    assert fields[fs.GRID] == {"timestamp", "frame_id", "pose", "column_count", "cell_size", "row_stride",
                               "cell_stride", "fields", "data"}
    assert fields[fs.SCENE_UPDATE] == {"deletions", "entities"}
    assert fields[fs.COMPRESSED_IMAGE] == {"timestamp", "frame_id", "data", "format"}
    grid = json.loads(fs.schema_bytes(fs.GRID))
    assert grid["properties"]["data"]["contentEncoding"] == "base64"


def test_schemas_pass_a_json_schema_validator_and_validate_the_messages(rollout):
    import jsonschema  # a declared dev dependency: the test fails, never skips, without it
    contents = read_mcap(rollout[0][0])
    validators = {}
    for name, data in contents.schemas.items():
        doc = json.loads(data)
        jsonschema.Draft202012Validator.check_schema(doc)
        validators[name] = jsonschema.Draft202012Validator(doc)
    for message in contents.messages:
        validators[message.schema].validate(message.data)


# -- round trip ------------------------------------------------------------------------------------------------

def test_message_counts_match_the_rollout(rollout):
    (path,), steps = rollout
    contents = read_mcap(path)
    assert contents.complete and contents.status == "complete" and contents.error is None
    counts = contents.topic_counts()
    n = len(steps)
    assert counts[TOPIC_TF] == counts[TOPIC_POSE] == counts[TOPIC_METRICS] == n
    assert counts[TOPIC_ACTION] == n - 1  # step 0 is the reset state, reached by no action
    assert counts[TOPIC_MAP] == counts[TOPIC_OBSTACLES] == counts[TOPIC_NFZ] == counts[TOPIC_SUMMARY] == 1
    changes = 1 + sum(not np.array_equal(a.uncovered, b.uncovered) for a, b in zip(steps, steps[1:], strict=False))
    assert counts[TOPIC_COVERAGE] == changes
    plans = [_overlay(s) for s in steps]
    assert counts[TOPIC_PLAN] == 1 + sum(a != b for a, b in zip(plans, plans[1:], strict=False))
    assert TOPIC_IMAGE not in counts


def test_actions_metrics_and_summary_round_trip(rollout):
    (path,), steps = rollout
    contents = read_mcap(path)
    actions = contents.on(TOPIC_ACTION)
    assert [a.data["value"] for a in actions] == [[float(s.action)] for s in steps[1:]]
    assert [a.data["label"] for a in actions] == [s.action_label for s in steps[1:]]
    metrics = contents.on(TOPIC_METRICS)
    assert [m.data["coverage"] for m in metrics] == pytest.approx([s.metrics["coverage"] for s in steps])
    summary = contents.on(TOPIC_SUMMARY)[0].data
    expected = dict(steps[-1].metrics)
    # The start as a (row, col) pair, which JSON keeps as a list; the rest are numbers.
    assert summary["metrics"].pop("start_cell") == list(expected.pop("start_cell"))
    assert summary["metrics"] == pytest.approx(expected)
    assert [m.log_time for m in contents.on(TOPIC_TF)] == [s.t_ns for s in steps]


def test_positions_follow_the_mujoco_map_frame(rollout):
    (path,), steps = rollout
    frame = MapFrame.from_map(load_map("urban"))
    for message, step in zip(read_mcap(path).on(TOPIC_TF), steps, strict=True):
        x, y = frame.cell_to_xy(*step.cell)
        t = message.data["translation"]
        assert (t["x"], t["y"], t["z"]) == pytest.approx((x, y, 10.0))
        assert message.data["parent_frame_id"] == "world" and message.data["child_frame_id"] == "uav"


def test_coverage_grid_decodes_to_the_coverage_layer(rollout):
    (path,), steps = rollout
    grid = read_mcap(path).on(TOPIC_COVERAGE)[-1].data
    gmap = load_map("urban")
    h, w = gmap.shape
    assert grid["column_count"] == w and grid["row_stride"] == w and grid["cell_stride"] == 1
    corner = grid["pose"]["position"]
    assert (corner["x"], corner["y"]) == pytest.approx((-w * gmap.cell_size / 2, -h * gmap.cell_size / 2))
    # Grid row 0 lies at the corner (south), so the data runs south to north: flip back to map rows.
    layer = np.frombuffer(base64.b64decode(grid["data"]), dtype=np.uint8).reshape(h, w)[::-1]
    last = steps[-1]
    expected = np.full((h, w), COVERAGE_NONE)
    expected[last.targets & ~last.uncovered] = COVERAGE_COVERED
    expected[last.targets & last.uncovered] = COVERAGE_UNCOVERED
    np.testing.assert_array_equal(layer, expected)


def test_static_layers_and_obstacle_cubes(rollout):
    (path,), _ = rollout
    contents = read_mcap(path)
    gmap = load_map("urban")
    grid = contents.on(TOPIC_MAP)[0].data
    assert [f["name"] for f in grid["fields"]] == ["obstacle", "nfz", "landing", "target", "height"]
    cells = np.frombuffer(base64.b64decode(grid["data"]), dtype=np.dtype(
        [("obstacle", "u1"), ("nfz", "u1"), ("landing", "u1"), ("target", "u1"), ("height", "<f4")]))
    cells = cells.reshape(gmap.shape)[::-1]
    np.testing.assert_array_equal(cells["obstacle"].astype(bool), gmap.obstacle)
    np.testing.assert_allclose(cells["height"], gmap.heights)
    cubes = contents.on(TOPIC_OBSTACLES)[0].data["entities"][0]["cubes"]
    area = sum(c["size"]["x"] * c["size"]["y"] for c in cubes)
    assert area == pytest.approx(gmap.obstacle.sum() * gmap.cell_size ** 2)
    heights = {round(c["size"]["z"], 3) for c in cubes}
    assert heights == {round(max(float(h), 1.0), 3) for h in gmap.heights[gmap.obstacle]}
    for c in cubes:  # boxes stand on the ground
        assert c["pose"]["position"]["z"] == pytest.approx(c["size"]["z"] / 2)


def test_plan_entities_and_deletions(tmp_path):
    gmap = load_map("urban")
    path = tmp_path / "plan.mcap"
    with RolloutLogger(path, gmap) as log:
        log.log_step(0, log.cell_position(0, 0), subgoal_cell=(2, 3), landmarks_cells=[(1, 1), (4, 4)])
        log.log_step(1, log.cell_position(0, 0), subgoal_cell=(2, 3), landmarks_cells=[(1, 1), (4, 4)])
        log.log_step(2, log.cell_position(0, 1))
    plans = read_mcap(path).on(TOPIC_PLAN)
    assert len(plans) == 2
    first = {e["id"]: e for e in plans[0].data["entities"]}
    x, y = MapFrame.from_map(gmap).cell_to_xy(2, 3)
    sphere = first["subgoal"]["spheres"][0]["pose"]["position"]
    assert (sphere["x"], sphere["y"]) == pytest.approx((x, y))
    assert len(first["landmarks"]["cubes"]) == 2
    assert {d["id"] for d in plans[1].data["deletions"]} == {"subgoal", "landmarks"}


def test_orientation_from_yaw_or_quaternion(tmp_path):
    np.testing.assert_allclose(quaternion_wxyz(math.pi / 2), [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    np.testing.assert_allclose(quaternion_wxyz([2.0, 0, 0, 0]), [1, 0, 0, 0])
    with pytest.raises(ValueError):
        quaternion_wxyz([0, 0, 0, 0])
    path = tmp_path / "q.mcap"
    with RolloutLogger(path, load_map("urban")) as log:
        log.log_step(0, (1.0, 2.0, 3.0), np.array([0.0, 0.0, 0.0, 1.0]))
    rotation = read_mcap(path).on(TOPIC_TF)[0].data["rotation"]
    assert rotation == {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}


def test_camera_frames_and_mapping_actions(tmp_path):
    from PIL import Image

    path = tmp_path / "img.mcap"
    frame = np.zeros((12, 16, 3), dtype=np.uint8)
    frame[:, :8] = 200
    png = tmp_path / "f.png"
    Image.fromarray(frame).save(png)
    with RolloutLogger(path, load_map("urban")) as log:
        log.log_step(0, (0, 0, 5), 0.0, {"waypoint": np.array([1.0, 2.0, 3.0]), "value": [7]}, image=frame)
        log.log_step(1, (0, 0, 5), 0.0, np.array([0.5, -0.5]), {"energy": float("nan")}, image=png.read_bytes())
    contents = read_mcap(path)
    images = contents.on(TOPIC_IMAGE)
    assert [i.data["format"] for i in images] == ["jpeg", "png"]
    assert base64.b64decode(images[0].data["data"])[:2] == b"\xff\xd8"
    actions = contents.on(TOPIC_ACTION)
    assert actions[0].data["waypoint"] == [1.0, 2.0, 3.0] and actions[0].data["value"] == [7]
    assert actions[1].data["value"] == [0.5, -0.5]
    assert contents.on(TOPIC_METRICS)[0].data["energy"] is None  # NaN is not JSON


def test_bad_input_is_refused(tmp_path):
    with RolloutLogger(tmp_path / "bad.mcap", load_map("urban")) as log:
        log.log_step(5, (0, 0, 1))
        with pytest.raises(ValueError, match="must not decrease"):
            log.log_step(4, (0, 0, 1))
        with pytest.raises(ValueError, match="3 finite numbers"):
            log.log_step(6, (0, float("nan"), 1))
        with pytest.raises(ValueError, match="shape"):
            log.log_step(6, (0, 0, 1), uncovered=np.ones((3, 3), dtype=bool))
    with pytest.raises(RuntimeError, match="closed"):
        log.log_step(7, (0, 0, 1))


# -- faults ----------------------------------------------------------------------------------------------------

KILLED_WRITER = textwrap.dedent("""
    import os, sys
    import numpy as np
    from hrgl_bench.maps.loader import load_map
    from hrgl_bench.media.mcap_log import RolloutLogger

    gmap = load_map("urban")
    log = RolloutLogger(sys.argv[1], gmap, chunk_size=4096)
    uncovered = gmap.target.copy()
    for step in range(int(sys.argv[2])):
        uncovered.flat[step % uncovered.size] = False
        log.log_step(step * 1000, log.cell_position(step % 18, 3), 0.0, step % 5, {"step": step},
                     uncovered=uncovered)
    os._exit(1)  # killed: no close(), no summary, no buffered data flushed by Python
""")


def test_killed_writer_leaves_its_complete_chunks_readable(tmp_path):
    path = tmp_path / "killed.mcap"
    steps = 300
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(path), str(steps)], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    contents = read_mcap(path)
    assert not contents.complete and contents.status == "truncated"
    assert "writer" in contents.error
    tf = contents.on(TOPIC_TF)
    # Complete chunks only: a prefix of the rollout, most of it, but not the unfinished last chunk.
    assert 0.5 * steps < len(tf) < steps
    assert [m.log_time for m in tf] == [1000 * i for i in range(len(tf))]
    summary = summarise_mcap(path)
    assert summary["status"] == "truncated" and summary["topics"][TOPIC_TF]["count"] == len(tf)
    assert "truncated" in format_summary(summary)


def test_every_truncation_point_reads_or_fails_clearly(rollout, tmp_path):
    data = rollout[0][0].read_bytes()
    cut_file = tmp_path / "cut.mcap"
    recovered = []
    for cut in np.linspace(0, len(data), 60).astype(int):
        cut_file.write_bytes(data[:cut])
        try:
            recovered.append(len(read_mcap(cut_file).messages))
        except McapReadError as exc:
            assert cut < 32 and "not a readable MCAP file" in str(exc)
    assert recovered == sorted(recovered) and recovered[-1] == len(read_mcap(rollout[0][0]).messages)


def test_an_exception_inside_the_logger_marks_the_file_aborted(tmp_path):
    path = tmp_path / "aborted.mcap"
    with pytest.raises(ZeroDivisionError), RolloutLogger(path, load_map("urban")) as log:
        log.log_step(0, (0, 0, 1))
        log.log_step(1, (0, 0, 1))
        _ = 1 / 0
    contents = read_mcap(path)
    assert contents.complete and contents.status == "aborted"
    assert "ZeroDivisionError" in contents.error
    assert contents.topic_counts()[TOPIC_TF] == 2


def test_not_an_mcap_file(tmp_path):
    bogus = tmp_path / "bogus.mcap"
    bogus.write_bytes(b"hello, this is not mcap at all")
    with pytest.raises(McapReadError, match="not a readable MCAP file"):
        read_mcap(bogus)


# -- inspect ---------------------------------------------------------------------------------------------------

def test_inspect_summary_counts(rollout, capsys):
    (path,), steps = rollout
    summary = summarise_mcap(path)
    counts = read_mcap(path).topic_counts()
    assert {t: e["count"] for t, e in summary["topics"].items()} == counts
    assert summary["topics"][TOPIC_COVERAGE]["schema"] == fs.GRID
    assert summary["message_count"] == sum(counts.values())
    assert summary["duration_s"] == pytest.approx(steps[-1].t_ns / 1e9)
    assert summary["episodes"][0]["coverage"] == pytest.approx(steps[-1].metrics["coverage"])
    assert summary["map"]["map"] == "urban" and summary["status"] == "complete"
    assert cli_main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert TOPIC_TF in out and "episode 0: coverage" in out


def test_inspect_cli_reports_a_bad_file(tmp_path, capsys):
    bogus = tmp_path / "bogus.mcap"
    bogus.write_bytes(b"nope")
    assert cli_main(["inspect", str(bogus)]) == 2  # bad input
    assert "not a readable MCAP file" in capsys.readouterr().err


def test_several_episodes_go_to_one_file_each(tmp_path):
    paths = log_grid_rollout(make_reference_policy("greedy"), _core(), tmp_path / "many.mcap", episodes=2)
    assert [p.name for p in paths] == ["many_ep000.mcap", "many_ep001.mcap"]
    for p in paths:
        assert summarise_mcap(p)["topics"][TOPIC_SUMMARY]["count"] == 1
