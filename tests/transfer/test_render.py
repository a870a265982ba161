"""Rollout videos and MCAP logs of the tiny run's agents, and the render command's bad input."""

import io
import math
from pathlib import Path

import pytest

from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.experiment.job import CheckpointLayoutError, JobSpec, save_agent
from hrgl_bench.media.mcap_read import read_mcap
from hrgl_bench.media.video import read_video
from hrgl_bench.transfer.jobs import TransferError
from hrgl_bench.transfer.render import RenderRequest, render_request
from tests.transfer.helpers import VIEW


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
    other = task_config_for_map("urban", local_size=9)
    agent = build_agent("hrl", method_config("hrl", {}, 0), other, 0)
    path = save_agent(tmp_path / "other.pt", agent, JobSpec("x", "hrl", "hrl", 0, other))
    with pytest.raises(CheckpointLayoutError, match="observation 'local'"):
        render_request(_request(tiny_run, tmp_path, checkpoint=path), io.StringIO())
