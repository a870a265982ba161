"""Grid-to-MuJoCo transfer: the tables on a tiny run, subgoal mode, rollout videos, and bad input."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import csv  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from hrgl_bench.agents.factory import build_agent, method_config  # noqa: E402
from hrgl_bench.envs.config import task_config_for_map  # noqa: E402
from hrgl_bench.experiment.job import JobSpec, save_agent  # noqa: E402
from hrgl_bench.media.video import read_video  # noqa: E402
from hrgl_bench.runner.run import RunOptions, run_benchmark  # noqa: E402
from hrgl_bench.transfer import (  # noqa: E402
    TRANSFER_COLUMNS,
    RenderRequest,
    SubgoalWaypointPolicy,
    TransferError,
    TransferOptions,
    VideoSettings,
    make_task,
    play_episodes,
    render_request,
    run_transfer,
    transfer_command,
)

# A one-map suite with a budget of seconds and short episodes: what the transfer code reads is what a real run
# writes, only smaller.
SUITE = """
[suite]
description = "transfer test"
map = "urban"
milestone = 0.3
seeds = [0, 1]

[env]
battery_range = [12, 14]
max_steps = 14
subgoal_horizon = 4

[learner]
hidden_sizes = [32]
batch_size = 8
buffer_size = 500

[methods.hrl]
[methods.greedy]

[profiles.smoke]
total_env_steps = 16
num_envs = 2
eval_every = 16
eval_episodes = 1
eval_envs = 1
final_episodes = 1
learner = { learning_starts = 8, train_every = 8 }
hierarchy = { high = { learning_starts = 4 } }

[profiles.quick]
total_env_steps = 32
eval_every = 16

[profiles.standard]
total_env_steps = 48
eval_every = 24

[profiles.paper]
total_env_steps = 64
eval_every = 32
"""
EPISODES = 2
VIEW = VideoSettings(width=96, height=72, fps=10.0, speed=40.0)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("transfer")
    suites = root / "suites"
    suites.mkdir()
    (suites / "tiny.toml").write_text(SUITE)
    out = root / "run"
    code = run_benchmark(RunOptions(suites=("tiny",), profile="smoke", workers=0, out=out, quiet=True, plots=False,
                                    suite_dirs=(suites,)), io.StringIO(), io.StringIO())
    assert code == 0
    return out, suites


@pytest.fixture(scope="module")
def report(tiny_run):
    out, suites = tiny_run
    options = TransferOptions(suites=("tiny",), out=out, episodes=EPISODES, modes=("discrete", "subgoal"),
                              variants=("wind", "noise"), workers=0, suite_dirs=(suites,))
    return run_transfer(options, io.StringIO())


def test_transfer_table_rows_columns_and_intervals(report):
    (table,) = report.tables
    assert table.suite == "tiny" and table.hierarchical == frozenset({"hrl"})
    assert [(r.method, r.mode) for r in table.transfer] == [("hrl", "discrete"), ("greedy", "discrete"),
                                                            ("hrl", "subgoal")]
    for row in table.transfer:
        assert row.seeds == 2 and set(row.cells) == {c.key for c in TRANSFER_COLUMNS}
        for key, value in row.cells.items():
            assert value.n == 2, key
            assert value.low <= value.point <= value.high, key
        gap = row.cells["gap"].point
        assert gap == pytest.approx(row.cells["coverage_mujoco"].point - row.cells["coverage_grid"].point)
        assert row.cells["flight_time"].point > 0 and row.cells["energy_kj"].point > 0


def test_every_unit_played_paired_episodes(report):
    keys = sorted(r.unit.key for r in report.units)
    # 2 jobs x 2 seeds: grid + discrete + 2 variants, and subgoal for hrl.
    assert len(keys) == 2 * (1 + 1 + 2) * 2 + 2
    for result in report.units:
        assert len(result.records) == EPISODES
        assert result.unit.episode_seed == 50_000 + result.unit.job.seed
    grid = next(r for r in report.units if r.unit.env == "grid" and r.unit.job.method == "greedy")
    flown = next(r for r in report.units if r.unit.key[:2] == grid.unit.key[:2] and r.unit.key[2] == grid.unit.key[2]
                 and r.unit.env == "mujoco" and r.unit.variant == "nominal")
    # Same episodes: the starts and batteries are drawn alike. On the grid every action costs one unit, so an
    # episode's budget is its steps plus the battery left, drawn from the suite's battery_range.
    assert all(12 <= r["steps"] + r["battery"] <= 14 for r in grid.records)
    # The undisturbed flight of the same planner on the same episodes covers exactly what the grid did, and
    # covers something (so the comparison is not of two empty episodes).
    assert [r["coverage"] for r in flown.records] == [r["coverage"] for r in grid.records]
    assert all(r["coverage"] > 0 for r in grid.records)


def test_robustness_table_has_every_variant(report):
    (table,) = report.tables
    assert table.variants == ("nominal", "wind", "noise") and table.robust_mode == "discrete"
    assert [r.method for r in table.robustness] == ["hrl", "greedy"]
    for row in table.robustness:
        for v in table.variants:
            assert row.cells[f"{v}:coverage"].n == 2
        # The change is the paired difference from nominal: with the same seeds, the difference of the means.
        for v in table.variants[1:]:
            expected = row.cells[f"{v}:coverage"].point - row.cells["nominal:coverage"].point
            assert row.cells[f"{v}:change"].point == pytest.approx(expected, abs=1e-12), v


def test_files_are_written(report):
    folder = report.out / "transfer"
    names = {p.name for p in folder.iterdir()}
    assert {"tiny_transfer.md", "tiny_transfer.csv", "tiny_robustness.md", "tiny_robustness.csv", "episodes.csv",
            "transfer.json"} <= names
    md = (folder / "tiny_transfer.md").read_text()
    assert "| method | mode | seeds | grid coverage % | MuJoCo coverage % | gap (pp) |" in md
    assert "tiny: discrete-mode transfer gap of the hierarchical methods: HRL" in md
    rows = list(csv.DictReader(io.StringIO((folder / "tiny_transfer.csv").read_text())))
    assert {r["metric"] for r in rows} == {c.key for c in TRANSFER_COLUMNS}
    episodes = list(csv.DictReader(io.StringIO((folder / "episodes.csv").read_text())))
    assert len(episodes) == EPISODES * len(report.units)
    assert {e["variant"] for e in episodes} == {"nominal", "wind", "noise"}
    document = json.loads((folder / "transfer.json").read_text())
    assert document["settings"]["episodes"] == EPISODES
    assert len(document["suites"]["tiny"]["transfer"]) == 3
    robust = (folder / "tiny_robustness.md").read_text()
    assert "| wind: coverage % (change pp); crashes % |" in robust and "noise: position noise sd 0.2 cells" in robust


def test_subgoal_mode_flies_to_a_subgoal_and_lands():
    config = task_config_for_map("urban", battery_range=(40, 40))
    agent = build_agent("hrl", method_config("hrl", {}, 0), config, 0)
    policy = SubgoalWaypointPolicy(agent, horizon=40)  # no re-decision on the way: the subgoal is 16 cells off
    task = make_task("mujoco", config, "subgoal", "nominal", 7)
    start = task.reset()
    assert start is not None
    goal_index = 0
    choices = iter([goal_index])
    land = agent.subgoals.land_action

    # A high level that picks one subgoal and then returns to land (a trained one decides the same way, by Q).
    def scripted(obs, explore, mask=None):
        return np.full(len(obs["battery"]), next(choices, land), dtype=np.int64)

    agent.high.act = scripted
    cells = []
    play_episodes(policy, task, 1, on_step=lambda t, a, s: cells.append(int(t.pos[0])))
    metrics = task.metrics_of(0)
    subgoal = int(agent.subgoals.cells[goal_index])
    assert subgoal in cells, "the vehicle flew to the subgoal"
    assert metrics["termination"] == "landed" and metrics["landed"]
    assert bool(task.map.landing.flat[cells[-1]])


def test_subgoal_mode_needs_a_waypoint_task_and_a_hierarchy():
    config = task_config_for_map("urban")
    agent = build_agent("hrl", method_config("hrl", {}, 0), config, 0)
    discrete = make_task("mujoco", config, "discrete", "nominal", 0)
    obs = discrete.reset()
    policy = SubgoalWaypointPolicy(agent)
    policy.begin_episodes(discrete, np.array([0]))
    with pytest.raises(TransferError, match="action_mode='waypoint'"):
        policy.act(obs, discrete)
    with pytest.raises(TransferError, match="needs a hierarchical agent"):
        SubgoalWaypointPolicy(build_agent("flat", method_config("flat", {}, 0), config, 0))


def _request(tiny_run, tmp_path, **kwargs) -> RenderRequest:
    out, suites = tiny_run
    values = {"suite": "tiny", "method": "hrl", "out": tmp_path / "video.mp4", "run": out, "profile": "smoke",
              "settings": VIEW, "suite_dirs": (suites,)}
    values.update(kwargs)
    return RenderRequest(**values)


def test_render_writes_a_decodable_mp4_and_mcap(tiny_run, tmp_path):
    err = io.StringIO()
    rollout = render_request(_request(tiny_run, tmp_path, mcap=tmp_path / "rollout.mcap"), err)
    assert "GL renderer: " in err.getvalue()
    info, frames = read_video(rollout.video)
    assert len(frames) == rollout.frames
    # A frame every speed / fps simulated seconds, plus the first and the last.
    expected = rollout.metrics["flight_time"] / VIEW.frame_period
    assert math.floor(expected) + 1 <= rollout.frames <= math.ceil(expected) + 2
    assert frames[0].shape == (VIEW.height, 2 * VIEW.width, 3)
    assert all(float(f.std()) > 5.0 for f in frames)
    from hrgl_bench.media.mcap_read import read_mcap

    contents = read_mcap(rollout.mcap)
    assert contents.topic_counts()["/action"] == rollout.metrics["steps"]
    assert contents.topic_counts()["/episode/summary"] == 1


def test_render_grid_rollout(tiny_run, tmp_path):
    rollout = render_request(_request(tiny_run, tmp_path, method="greedy", grid=True), io.StringIO())
    _, frames = read_video(rollout.video)
    assert len(frames) == rollout.frames == rollout.metrics["steps"] + 1


@pytest.mark.parametrize("kwargs,match", [
    ({"suite": "atlantis"}, "unknown suite 'atlantis'"),
    ({"method": "hrgl"}, "unknown method 'hrgl' for suite 'tiny' \\(it has: hrl, greedy\\)"),
    ({"checkpoint": Path("/nonexistent/checkpoint.pt")}, "checkpoint not found: /nonexistent/checkpoint.pt"),
    ({"seed": 5, "run": Path("/nonexistent")}, "checkpoint not found: .*seed5/checkpoint.pt; train it with"),
    ({"method": "greedy", "checkpoint": Path("x.pt")}, "classical reference 'greedy': it has no checkpoint"),
    ({"variant": "gale"}, "unknown robustness variant 'gale'"),
])
def test_render_bad_input(tiny_run, tmp_path, kwargs, match):
    with pytest.raises(TransferError, match=match):
        render_request(_request(tiny_run, tmp_path, **kwargs), io.StringIO())


def test_render_refuses_a_checkpoint_of_another_layout(tiny_run, tmp_path):
    from hrgl_bench.experiment.job import CheckpointLayoutError

    other = task_config_for_map("urban", local_size=9)
    agent = build_agent("hrl", method_config("hrl", {}, 0), other, 0)
    path = save_agent(tmp_path / "other.pt", agent, JobSpec("x", "hrl", "hrl", 0, other))
    with pytest.raises(CheckpointLayoutError, match="observation 'local'"):
        render_request(_request(tiny_run, tmp_path, checkpoint=path), io.StringIO())


def test_transfer_command_reports_bad_input(tiny_run):
    out, suites = tiny_run
    err = io.StringIO()
    code = transfer_command(TransferOptions(suites=("tiny",), out=out, methods=("hrgl",), workers=0,
                                            suite_dirs=(suites,)), io.StringIO(), err)
    assert code == 2 and "unknown method 'hrgl' for suite 'tiny' (it has: hrl, greedy)" in err.getvalue()
    err = io.StringIO()
    assert transfer_command(TransferOptions(suites=("nosuch",), out=out, workers=0, suite_dirs=(suites,)),
                            io.StringIO(), err) == 2
    assert "unknown suite 'nosuch'" in err.getvalue()
    err = io.StringIO()
    assert transfer_command(TransferOptions(suites=("tiny",), out=out.parent / "empty", workers=0,
                                            suite_dirs=(suites,)), io.StringIO(), err) == 2
    assert "not an hrgl-bench run directory" in err.getvalue()


def test_run_transfer_switch_evaluates_the_finished_run(tiny_run, monkeypatch, tmp_path):
    import shutil

    from hrgl_bench.cli import build_parser
    from hrgl_bench.transfer import run_after_benchmark

    source, suites = tiny_run
    out = shutil.copytree(source, tmp_path / "run")  # this run's transfer files must not replace the fixture's
    monkeypatch.setenv("HRGL_BENCH_SUITES", str(suites))
    args = build_parser().parse_args(["run", "--suite", "tiny", "--profile", "smoke", "--out", str(out), "--workers",
                                      "0", "--transfer", "--transfer-episodes", "1", "--transfer-variants", "none",
                                      "--methods", "greedy"])
    printed, err = io.StringIO(), io.StringIO()
    assert run_after_benchmark(args, printed, err) == 0, err.getvalue()
    assert "### tiny: grid to MuJoCo transfer" in printed.getvalue()
    assert "| Greedy frontier | discrete | 2 |" in printed.getvalue()
    assert "4 evaluations of 1 episodes" in err.getvalue()
