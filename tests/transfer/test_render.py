"""Rollout videos and MCAP logs of the tiny run's agents, and the render command's bad input."""

import base64
import io
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hrgl_bench.agents.factory import build_agent, method_config
from hrgl_bench.cli import main as cli_main
from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.exit_codes import EXIT_USAGE
from hrgl_bench.experiment.job import CheckpointLayoutError, JobSpec, save_agent
from hrgl_bench.media import foxglove_schemas as fs
from hrgl_bench.media.mcap_messages import TOPIC_IMAGE, TOPIC_POSE
from hrgl_bench.media.mcap_read import read_mcap
from hrgl_bench.media.mujoco_frames import LEGEND_HEIGHT
from hrgl_bench.media.video import VideoExtraMissing
from hrgl_bench.transfer.render import McapSettings, RenderRequest, render_request
from hrgl_bench.transfer.terms import TransferError
from tests.media.helpers import read_video
from tests.media.test_foxglove_official import official, validator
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
    assert frames[0].shape == (VIEW.height + LEGEND_HEIGHT, 2 * VIEW.width, 3)  # the views over the legend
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


# --- MCAP without an MP4, poses at the flight rate, camera frames (issue 18) ---------------------------------


def _pose_times(contents) -> list[float]:
    return [m.log_time / 1e9 for m in contents.on(TOPIC_POSE)]


def test_mcap_alone_needs_no_video_and_logs_poses_at_the_flight_rate(tiny_run, tmp_path):
    rollout = render_request(_request(tiny_run, tmp_path, method="greedy", out=None, mcap=tmp_path / "a.mcap"),
                             io.StringIO())
    assert rollout.video is None and not (tmp_path / "video.mp4").exists() and rollout.frames == 0
    contents = read_mcap(rollout.mcap)
    times = _pose_times(contents)
    flight = rollout.metrics["flight_time"]
    assert flight > 5.0  # the tiny task's episode flies for tens of seconds: a rate is measurable
    # 20 Hz by default: one pose per 0.05 s of flight (at control ticks, 0.02 s apart), besides one per action.
    assert len(times) >= 20 * flight
    assert max(np.diff(times)) <= 0.05 + 0.02 + 1e-6
    assert contents.topic_counts()["/tf"] == len(times)
    assert contents.topic_counts()["/action"] == rollout.metrics["steps"]  # the per-action records stay as they were
    assert TOPIC_IMAGE not in contents.topic_counts()


def test_the_pose_rate_is_configurable_and_camera_frames_come_when_asked(tiny_run, tmp_path):
    settings = McapSettings(pose_hz=5.0, images=True, image_hz=1.0)
    rollout = render_request(_request(tiny_run, tmp_path, method="greedy", out=None, mcap=tmp_path / "b.mcap",
                                      mcap_settings=settings), io.StringIO())
    contents = read_mcap(rollout.mcap)
    flight, steps = rollout.metrics["flight_time"], rollout.metrics["steps"]
    # 5 Hz of flight plus the one pose each action logs (and the start's).
    assert 5 * flight - 1 <= len(_pose_times(contents)) <= 5 * flight + steps + 2
    images = contents.on(TOPIC_IMAGE)
    assert math.floor(flight) <= len(images) <= math.ceil(flight) + 1
    frame = np.asarray(Image.open(io.BytesIO(base64.b64decode(images[-1].data["data"]))))
    assert frame.shape == (VIEW.height, VIEW.width, 3) and float(frame.std()) > 5.0  # the chase view, not blank
    validators = {name: validator(official(name)) for name in fs.FOXGLOVE_SCHEMAS}
    for message in contents.messages:
        if message.schema in validators:
            validators[message.schema].validate(message.data)


def test_the_grid_logs_mcap_without_an_mp4(tiny_run, tmp_path):
    rollout = render_request(_request(tiny_run, tmp_path, method="greedy", grid=True, out=None,
                                      mcap=tmp_path / "g.mcap"), io.StringIO())
    assert rollout.video is None and rollout.metrics["steps"] >= 1
    assert read_mcap(rollout.mcap).topic_counts()["/episode/summary"] == 1


@pytest.mark.parametrize("kwargs", [{"pose_hz": 0}, {"pose_hz": -1.0}, {"image_hz": float("nan")},
                                    {"pose_hz": True}])
def test_bad_mcap_rates_are_named(kwargs):
    name, value = next(iter(kwargs.items()))
    with pytest.raises(ValueError, match=f"{name} must be a positive number of messages per simulated second, "
                                         f"got {value!r}"):
        McapSettings(**kwargs)


def test_an_mp4_without_the_video_extra_is_one_line(tiny_run, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(VideoExtraMissing) as info:
        render_request(_request(tiny_run, tmp_path, method="greedy"), io.StringIO())
    assert str(info.value) == ("writing or reading an MP4 needs imageio-ffmpeg, the video extra: "
                               "pip install 'hrgl-bench[video]'")
    # The MCAP log alone still works without it.
    rollout = render_request(_request(tiny_run, tmp_path, method="greedy", out=None, mcap=tmp_path / "c.mcap"),
                             io.StringIO())
    assert read_mcap(rollout.mcap).complete


@pytest.mark.parametrize("argv,words", [
    ([], "give --out FILE.mp4, --mcap FILE.mcap or both"),
    (["--out", "x.mp4", "--mcap-images"], "give --mcap FILE.mcap too"),
    (["--mcap", "x.mcap", "--mcap-pose-hz", "0"], "--mcap-pose-hz must be a positive number"),
])
def test_the_render_command_names_what_is_missing_in_one_line(tiny_run, tmp_path, capsys, argv, words):
    out, suites = tiny_run
    code = cli_main(["render", "--suite", str(suites / "tiny.toml"), "--method", "greedy", "--run", str(out),
                     "--profile", "smoke", *argv])
    err = capsys.readouterr().err.strip()
    assert code == EXIT_USAGE and words in err and "\n" not in err
