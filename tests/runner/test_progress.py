"""The progress displays: per-job lines, the overall count and the ETA."""

from __future__ import annotations

import io

from rich.console import Console

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.experiment.job import JobSpec
from hrgl_bench.experiment.train import TrainConfig
from hrgl_bench.runner.executor import JobFinished, JobProgress, JobResult, JobStarted, JobTask
from hrgl_bench.runner.progress import LiveDisplay, LogDisplay, RunTracker, format_duration, job_work


def task(method: str, base: str, seed: int) -> JobTask:
    spec = JobSpec("urban", method, base, seed, TaskConfig(map="urban", max_steps=100), {},
                   TrainConfig(total_env_steps=1000, eval_every=500), final_episodes=10)
    return JobTask(spec, "/nowhere", {})


def events():
    yield JobStarted("urban/flat/seed0", "pid 1")
    yield JobProgress("urban/flat/seed0", 500, 1000, {"coverage": 0.25})
    yield JobFinished(JobResult("urban/flat/seed0", "complete", 2.0, {"coverage": 0.5}))
    yield JobStarted("urban/greedy/seed0", "pid 1")
    yield JobFinished(JobResult("urban/greedy/seed0", "failed", 0.1, message="ValueError: boom\nmore"))


def tracker() -> RunTracker:
    tasks = [task("flat", "flat", 0), task("greedy", "greedy", 0)]
    return RunTracker({t.job_id: t for t in tasks}, skipped=3)


def test_work_weighs_training_and_final_episodes():
    assert job_work(task("flat", "flat", 0)) == 1000 + 10 * 100
    assert job_work(task("greedy", "greedy", 0)) == 10 * 100


def test_eta_scales_elapsed_time_by_remaining_work():
    t = tracker()
    t.on_event(JobProgress("urban/flat/seed0", 500, 1000, {}))
    t.start -= 10.0  # ten seconds in, a quarter of the work done (500 of 3000 units... plus nothing else)
    done = t.finished_work()
    assert done == 1000.0
    assert abs(t.eta() - 10.0 * (3000 - 1000) / 1000) < 0.5
    assert format_duration(3725) == "1:02:05" and format_duration(65) == "01:05"
    assert format_duration(float("nan")) == "--:--"


def test_log_display_lines():
    stream = io.StringIO()
    display = LogDisplay(tracker(), stream)
    for event in events():
        display.on_event(event)
    text = stream.getvalue()
    assert "start urban/flat/seed0 (pid 1)" in text
    assert "[1/2] urban/flat/seed0: coverage 50.0% in 2.0 s; ETA" in text
    assert "[2/2] urban/greedy/seed0: FAILED: ValueError: boom; ETA 00:00" in text
    assert display.tracker.summary().startswith("2/2 jobs done (1 failed, 3 skipped as complete)")


def test_live_display_renders_jobs_and_overall():
    stream = io.StringIO()
    console = Console(file=stream, force_terminal=True, width=140)
    display = LiveDisplay(tracker(), console)
    with display:
        for event in events():
            display.on_event(event)
    text = stream.getvalue()
    assert "urban/flat/seed0" in text and "overall" in text and "ETA" in text
    assert "FAILED: ValueError: boom" in text
    assert not display.rows  # finished jobs leave the panel
