"""The progress displays: per-job lines, the overall count and the ETA."""

from __future__ import annotations

import io

from rich.console import Console

from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.experiment.budget import TrainConfig
from hrgl_bench.experiment.job import JobSpec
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


def hierarchical_tracker(tmp_path) -> RunTracker:
    """Two HRL jobs of one suite run (sharing one low level) and a greedy one, with job directories under tmp."""
    tasks = []
    for method, base, seed in (("hrl", "hrl", 0), ("hrl", "hrl", 1), ("greedy", "greedy", 0)):
        spec = JobSpec("urban", method, base, seed, TaskConfig(map="urban", max_steps=100),
                       {"pretrain_low_steps": 4000}, TrainConfig(total_env_steps=1000, eval_every=500),
                       final_episodes=10)
        tasks.append(JobTask(spec, str(tmp_path / "urban" / method / f"seed{seed}"), {}))
    return RunTracker({t.job_id: t for t in tasks})


def test_the_shared_pretraining_is_work_once_and_counts_as_it_goes(tmp_path):
    t = hierarchical_tracker(tmp_path)
    assert len(set(t.pretrain_of.values())) == 1 and list(t.pretrain_steps.values()) == [4000]
    training = 2 * (1000 + 1000) + 1000
    assert t.total_work == training + 4000  # counted once for both HRL jobs
    t.on_event(JobProgress("urban/hrl/seed1", 0, 4000, {}, phase="pretraining"))  # waiting for seed 0's
    t.on_event(JobProgress("urban/hrl/seed0", 1000, 4000, {}, phase="pretraining"))
    assert t.finished_work() == 1000
    t.on_event(JobProgress("urban/hrl/seed1", 500, 1000, {"coverage": 0.2}))  # it has the low level: all of it
    assert t.finished_work() == 4000 + 0.5 * 2000
    # A low level already in the run's cache costs nothing.
    key = next(iter(t.pretrain_steps))
    (tmp_path / "urban" / "pretrained").mkdir(parents=True)
    (tmp_path / "urban" / "pretrained" / f"low-{key}.pt").write_bytes(b"")
    assert hierarchical_tracker(tmp_path).total_work == training


def test_displays_say_the_shared_low_level_is_pretraining(tmp_path):
    stream = io.StringIO()
    display = LogDisplay(hierarchical_tracker(tmp_path), stream)
    display.on_event(JobStarted("urban/hrl/seed0", "pid 1"))
    for done in range(0, 4001, 100):
        display.on_event(JobProgress("urban/hrl/seed0", done, 4000, {}, phase="pretraining"))
    lines = [line for line in stream.getvalue().splitlines() if "shared low level" in line]
    assert "pretraining it, or waiting for the job that does" in lines[0]
    assert [line.split("level ")[1].split(" steps")[0] for line in lines[1:]] == [
        "1000/4000", "2000/4000", "3000/4000", "4000/4000"]  # a line a quarter, not one per report
    console = Console(file=io.StringIO(), width=160, force_terminal=False)
    live = LiveDisplay(hierarchical_tracker(tmp_path), console)
    with live:
        live.on_event(JobStarted("urban/hrl/seed0", "pid 1"))
        live.on_event(JobProgress("urban/hrl/seed0", 2000, 4000, {}, phase="pretraining"))
        (row,) = live.progress.tasks[1:]
        assert row.fields["info"] == "pretraining the shared low level 2000/4000 steps" and row.total == 4000
        live.on_event(JobProgress("urban/hrl/seed0", 500, 1000, {"coverage": 0.25}))
        assert row.total == 1000 and "coverage 25.0%" in row.fields["info"]


def test_the_estimate_before_a_run_is_its_work_at_the_measured_pace():
    from hrgl_bench.runner.progress import PACE_ENV_STEPS_PER_S

    t = tracker()  # 3000 env steps of work
    assert t.estimate(1) == 3000 / PACE_ENV_STEPS_PER_S
    assert t.estimate(2) == 3000 / PACE_ENV_STEPS_PER_S / 2
    assert t.estimate(8) == t.estimate(2)  # no more parallel jobs than jobs
    assert t.estimate(0) == t.estimate(1)  # --workers 0 runs them one by one
