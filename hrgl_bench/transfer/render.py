"""Rollout videos and MCAP logs of one agent: a MuJoCo evaluation episode as an H.264 MP4 (top and chase views
side by side) and/or an MCAP log for Foxglove, the grid rollout likewise, one showcase per (suite, method) of a run,
and the ``render`` command's resolution of a suite, method, seed and checkpoint."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hrgl_bench.agents.registry import LEARNED
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.quadrotor.disturbances import variant
from hrgl_bench.media.mcap_log import RolloutLogger, log_grid_rollout
from hrgl_bench.media.mcap_messages import TOPIC_SUMMARY
from hrgl_bench.media.mcap_read import read_mcap
from hrgl_bench.media.mujoco_frames import MujocoFrameRenderer
from hrgl_bench.media.video import VideoWriter, render_grid_rollout
from hrgl_bench.runner.executor import map_in_workers
from hrgl_bench.runner.profiles import check_profile
from hrgl_bench.runner.results import CHECKPOINT, JobPaths
from hrgl_bench.runner.run import default_out
from hrgl_bench.runner.suites import SuiteError, UnknownNameError, find_suite, load_suite
from hrgl_bench.seeding import EVAL_SEED_BASE
from hrgl_bench.transfer.evaluate import make_task, play_episodes
from hrgl_bench.transfer.jobs import SuiteJobs, TransferJob
from hrgl_bench.transfer.policy import build_policy, plan_cells
from hrgl_bench.transfer.tables import TRANSFER_DIR
from hrgl_bench.transfer.terms import MCAP_IMAGE_HZ, MCAP_POSE_HZ, MUJOCO, NOMINAL, TransferError

VIDEO_DIR = "videos"


@dataclass(frozen=True)
class VideoSettings:
    """How a MuJoCo rollout becomes a video: the size of each view, the frame rate and the playback speed."""

    width: int = 480
    height: int = 360
    fps: float = 10.0
    speed: float = 10.0
    """Simulated seconds per second of video: a frame every ``speed / fps`` simulated seconds."""

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16:
            raise ValueError(f"views must be at least 16x16 pixels, got {self.width}x{self.height}")
        if not (self.fps > 0 and self.speed > 0):
            raise ValueError(f"fps and speed must be positive, got {self.fps} and {self.speed}")

    @property
    def frame_period(self) -> float:
        return self.speed / self.fps


@dataclass(frozen=True)
class McapSettings:
    """What a MuJoCo rollout's MCAP log holds besides one record per action (an action flies for seconds)."""

    pose_hz: float = MCAP_POSE_HZ
    """Vehicle poses (``/tf``, ``/uav/pose``) per simulated second during the flight, so that a player shows it
    fly; at most the controller's rate (50 Hz by default), since poses are taken at control ticks."""
    images: bool = False
    """Chase-camera frames on ``/camera/image``."""
    image_hz: float = MCAP_IMAGE_HZ
    """Camera frames per simulated second when ``images`` is on."""

    def __post_init__(self) -> None:
        for name in ("pose_hz", "image_hz"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
                raise ValueError(f"{name} must be a positive number of messages per simulated second, got {value!r}")


@dataclass(frozen=True)
class RolloutReport:
    """What :func:`render_rollout` wrote."""

    metrics: dict[str, Any]
    video: Path | None = None
    frames: int = 0
    size: tuple[int, int] = (0, 0)
    fps: float = 0.0
    mcap: Path | None = None
    gl_renderer: str | None = None
    wall_time: float = 0.0


class _FrameRecorder:
    """Renders a frame every ``period`` simulated seconds (a tick hook) and on demand."""

    def __init__(self, task, policy, renderer, writer, period: float, caption: str):
        self.task, self.policy, self.renderer, self.writer = task, policy, renderer, writer
        self.period, self.caption = period, caption
        self.next_time = 0.0
        self.trail: list[np.ndarray] = []
        self.frames = 0

    def tick(self, task) -> None:
        if task.data.time >= self.next_time:
            self.capture()

    def capture(self) -> None:
        task = self.task
        self.next_time = float(task.data.time) + self.period
        self.trail.append(task.follower.position)
        subgoal, landmarks = plan_cells(self.policy, task)
        altitude = task.quad.altitude
        frame = self.renderer.render(
            task.data, uncovered=task.coverage.uncovered_map(0), trail=np.array(self.trail),
            subgoal=None if subgoal is None else (*task.frame.cell_to_xy(*subgoal), altitude),
            landmarks=[(*task.frame.cell_to_xy(*cell), altitude) for cell in landmarks],
            footprint=task.sensor_footprint,
            caption=f"{self.caption}  t {task.data.time:5.1f} s  coverage {task.metrics_of(0)['coverage']:.0%}")
        self.writer.write(frame)
        self.frames += 1


def _time_ns(task) -> int:
    return int(round(float(task.data.time) * 1e9))


def _vehicle_pose(task) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle's world position and its (w, x, y, z) attitude, as the MCAP log records them."""
    adr = task.follower.binding.qpos_adr
    return task.follower.position, task.data.qpos[adr + 3:adr + 7].copy()


class _Schedule:
    """Due times every ``period`` simulated seconds from 0. The next one is counted from the last due time, not from
    the tick that met it, so the rate holds on average although ticks fall between due times."""

    def __init__(self, period: float):
        self.period, self.next = float(period), 0.0

    def due(self, t: float) -> bool:
        if t + 1e-9 < self.next:
            return False
        self.next += self.period * max(1, math.floor((t - self.next) / self.period) + 1)
        return True


class _McapFlightSampler:
    """A tick hook: the vehicle's pose every ``1 / pose_hz`` simulated seconds, and a chase-camera frame every
    ``1 / image_hz`` when a renderer is given."""

    def __init__(self, logger, settings: McapSettings, renderer=None, camera: str | None = None):
        self.logger, self.renderer, self.camera = logger, renderer, camera
        self.poses = _Schedule(1.0 / settings.pose_hz)
        self.images = _Schedule(1.0 / settings.image_hz) if renderer is not None else None

    def tick(self, task) -> None:
        t = float(task.data.time)
        if self.poses.due(t):
            self.logger.log_pose(_time_ns(task), *_vehicle_pose(task))
        if self.images is not None and self.images.due(t):
            view = self.renderer.render_views(task.data, uncovered=task.coverage.uncovered_map(0),
                                              footprint=task.sensor_footprint, cameras=(self.camera,))[0]
            self.logger.log_image(_time_ns(task), view)


class _McapStepLogger:
    """Logs the rollout's pose, action, metrics, coverage and plan after every action."""

    def __init__(self, logger, policy):
        self.logger, self.policy = logger, policy

    def __call__(self, task, action, step: int) -> None:
        state = task.metrics_of(0)
        subgoal, landmarks = plan_cells(self.policy, task)
        label = ""
        if action is not None and np.asarray(action).size == 1:
            action = int(np.asarray(action).reshape(-1)[0])
            label = task.actions[action].name
        elif action is not None:
            action = np.asarray(action, dtype=np.float64).reshape(-1).tolist()
        self.logger.log_step(_time_ns(task), *_vehicle_pose(task), action, state, action_label=label,
                             uncovered=task.coverage.uncovered_map(0), subgoal_cell=subgoal, landmarks_cells=landmarks)
        if task.done[0]:
            self.logger.log_episode_summary(state)


class _StepHandler:
    """The per-action callback of a rendered rollout: the first and last frames, and the MCAP log."""

    def __init__(self, recorder: _FrameRecorder | None, log_step: _McapStepLogger | None):
        self.recorder, self.log_step = recorder, log_step

    def __call__(self, task, action, step: int) -> None:
        if self.recorder is not None and (step == 0 or task.done[0]):
            # The first frame shows the start, the last one the end state, whatever the frame clock says.
            if step == 0:
                self.recorder.trail.clear()
            self.recorder.capture()
        if self.log_step is not None:
            self.log_step(task, action, step)


def render_rollout(policy, task_config: TaskConfig, *, video: Path | None, mcap: Path | None = None,
                   mode: str = "discrete", variant_name: str = NOMINAL, episode_seed: int = EVAL_SEED_BASE,
                   settings: VideoSettings | None = None, caption: str = "", err: TextIO | None = None,
                   mcap_settings: McapSettings | None = None) -> RolloutReport:
    """Fly one evaluation episode of ``policy`` in MuJoCo and write it as an H.264 MP4 (top and chase views side
    by side, covered cells tinted, the trail, the current subgoal and landmarks) and/or an MCAP log (poses at
    ``mcap_settings.pose_hz``, chase-camera frames if it asks for them; views of ``settings``' size).

    The renderer and its GL context are made here, in the calling process; the GL renderer is logged to ``err``.
    """
    if video is None and mcap is None:
        raise ValueError("render_rollout needs a video path, an MCAP path or both")
    err = err or sys.stderr
    settings = settings or VideoSettings()
    mcap_settings = mcap_settings or McapSettings()
    images = mcap is not None and mcap_settings.images
    start = time.perf_counter()
    task = make_task(MUJOCO, task_config, mode, variant_name, episode_seed,
                     render_size=(settings.height, settings.width) if video is not None or images else None)
    renderer = writer = recorder = logger = None
    gl_renderer = None
    try:
        if video is not None or images:
            renderer = MujocoFrameRenderer(task.model, settings.width, settings.height,
                                           target_geom_ids=task.scene.target_geom_ids(task.model))
            gl_renderer = renderer.gl_renderer
            print(f"GL renderer: {gl_renderer}", file=err, flush=True)
        if video is not None:
            writer = VideoWriter(video, settings.fps, renderer.size)
            recorder = _FrameRecorder(task, policy, renderer, writer, settings.frame_period, caption)
            task.tick_hooks.append(recorder.tick)
        if mcap is not None:
            logger = RolloutLogger(mcap, task.map, targets=task.coverage.target_map(0), altitude=task.quad.altitude)
            sampler = _McapFlightSampler(logger, mcap_settings, renderer if images else None,
                                         task.scene.chase_camera_name)
            task.tick_hooks.append(sampler.tick)
        handler = _StepHandler(recorder, None if logger is None else _McapStepLogger(logger, policy))
        metrics = play_episodes(policy, task, 1, handler)[0]
    except BaseException as exc:
        if logger is not None:
            logger.close(error=f"{type(exc).__name__}: {exc}")
        raise
    finally:
        if writer is not None:
            writer.close()
        if renderer is not None:
            renderer.close()
        task.close()
    if logger is not None:
        logger.close()
    return RolloutReport(metrics, video, writer.frames if writer else 0, writer.size if writer else (0, 0),
                         settings.fps if video else 0.0, mcap, gl_renderer, time.perf_counter() - start)


def render_grid(policy, task_config: TaskConfig, video: Path | None, *, mcap: Path | None = None,
                episode_seed: int = EVAL_SEED_BASE, fps: float = 5.0) -> RolloutReport:
    """One grid evaluation episode of ``policy`` as an MP4 and/or an MCAP log, with its subgoal and landmarks."""
    if video is None and mcap is None:
        raise ValueError("render_grid needs a video path, an MCAP path or both")
    start = time.perf_counter()

    def overlay(step) -> dict[str, Any]:
        subgoal, landmarks = plan_cells(policy, step.core)
        return {"subgoal_cell": subgoal, "landmarks": landmarks}

    metrics: dict[str, Any] = {}
    frames, size = 0, (0, 0)
    if video is not None:
        result = render_grid_rollout(policy, GridCore(task_config, 1, seed=episode_seed), video, fps=fps,
                                     overlay_fn=overlay)
        metrics, frames, size = result.episodes[0] if result.episodes else {}, result.frames, result.size
    if mcap is not None:
        # The same episode again (the core is seeded alike), logged instead of drawn.
        log_grid_rollout(policy, GridCore(task_config, 1, seed=episode_seed), mcap, overlay_fn=overlay)
        if video is None:
            summaries = read_mcap(mcap).on(TOPIC_SUMMARY)
            metrics = dict(summaries[0].data["metrics"]) if summaries else {}
    return RolloutReport(metrics, None if video is None else Path(video), frames, size, fps if video else 0.0,
                         None if mcap is None else Path(mcap), None, time.perf_counter() - start)


@dataclass(frozen=True)
class ShowcaseUnit:
    """One rollout of a job rendered to a video and/or logged to MCAP (run in a worker)."""

    job: TransferJob
    video: Path | None
    mcap: Path | None
    settings: VideoSettings
    mcap_settings: McapSettings = field(default_factory=McapSettings)


def render_showcase(unit: ShowcaseUnit) -> RolloutReport:
    job = unit.job
    policy = build_policy(job.base, job.seed, job.task, job.checkpoint, "discrete", job.method, job.params)
    report = render_rollout(policy, job.task, video=unit.video, mcap=unit.mcap,
                            episode_seed=EVAL_SEED_BASE + job.seed, settings=unit.settings,
                            caption=f"{job.suite} {job.label} seed {job.seed}", mcap_settings=unit.mcap_settings)
    return report


def render_showcases(out: Path, suites: Sequence[SuiteJobs], settings: VideoSettings | None, *, video: bool,
                     mcap: bool, workers: int, err: TextIO,
                     mcap_settings: McapSettings | None = None) -> list[RolloutReport]:
    """One rollout per (suite, method), the first seed's job, discrete mode: ``OUT/videos/<suite>_<method>.mp4``
    (``video``) and ``OUT/transfer/mcap/<suite>_<method>.mcap`` (``mcap``, as ``mcap_settings`` say), in
    ``workers`` processes."""
    settings = settings or VideoSettings()
    mcap_settings = mcap_settings or McapSettings()
    units = []
    for suite in suites:
        for method in suite.labels:
            job = min((j for j in suite.jobs if j.method == method), key=lambda j: j.seed)
            name = f"{suite.name}_{method}"
            units.append(ShowcaseUnit(job, Path(out) / VIDEO_DIR / f"{name}.mp4" if video else None,
                                      Path(out) / TRANSFER_DIR / "mcap" / f"{name}.mcap" if mcap else None,
                                      settings, mcap_settings))

    def progress(report: RolloutReport) -> None:
        wrote = ", ".join(str(p) for p in (report.video, report.mcap) if p is not None)
        print(f"  wrote {wrote} ({report.frames} frames, {report.wall_time:.1f} s)", file=err, flush=True)

    print(f"hrgl-bench: rendering {len(units)} rollouts", file=err, flush=True)
    return map_in_workers(render_showcase, units, workers, progress)


@dataclass(frozen=True)
class RenderRequest:
    suite: str
    method: str
    out: Path | None
    """The MP4 to write (None: the MCAP log only)."""
    checkpoint: Path | None = None
    seed: int | None = None
    run: Path | None = None
    profile: str = "quick"
    mode: str = "discrete"
    variant: str = NOMINAL
    grid: bool = False
    mcap: Path | None = None
    settings: VideoSettings = field(default_factory=VideoSettings)
    suite_dirs: tuple[Path, ...] | None = None
    mcap_settings: McapSettings = field(default_factory=McapSettings)


def _job_spec(suite, method: str, seed: int | None, profile: str):
    """The runner's job spec of (suite, method, seed)."""
    if method not in suite.methods:
        raise TransferError(f"unknown method '{method}' for suite '{suite.name}' (it has: {', '.join(suite.methods)})")
    listed = suite.header.seeds
    seed = listed[0] if seed is None else seed
    if seed < 0:
        raise TransferError(f"--seed must be >= 0, got {seed}")
    count = len(listed) if seed in listed else len(listed) + max(0, seed - max(listed))
    for spec in suite.jobs(profile, [method], count):
        if spec.seed == seed:
            return spec
    raise TransferError(f"seed {seed} is not a seed of suite '{suite.name}' (its seeds: {list(listed)} and the "
                        f"integers after them)")


def render_request(request: RenderRequest, err: TextIO) -> RolloutReport:
    """Resolve the suite, method, seed and checkpoint of a render and render it."""
    try:
        check_profile(request.profile)
        suite = load_suite(find_suite(request.suite, list(request.suite_dirs) if request.suite_dirs else None))
        variant(request.variant)
    except (SuiteError, UnknownNameError, ValueError) as exc:
        raise TransferError(str(exc)) from None
    spec = _job_spec(suite, request.method, request.seed, request.profile)
    task = spec.eval_task or spec.task
    checkpoint = _checkpoint_of(request, suite, spec)
    mode = "discrete" if request.grid else request.mode
    policy = build_policy(spec.base, spec.seed, task, checkpoint, mode, spec.method, spec.params)
    episode_seed = EVAL_SEED_BASE + spec.seed
    if request.grid:
        return render_grid(policy, task, request.out, mcap=request.mcap, episode_seed=episode_seed)
    label = suite.methods[spec.method].label
    return render_rollout(policy, task, video=request.out, mcap=request.mcap, mode=mode,
                          variant_name=request.variant, episode_seed=episode_seed, settings=request.settings,
                          caption=f"{suite.name} {label} seed {spec.seed} {mode}", err=err,
                          mcap_settings=request.mcap_settings)


def _checkpoint_of(request: RenderRequest, suite, spec) -> Path | None:
    """The checkpoint a render loads: ``--checkpoint``, else the job's in the run directory; none for a classical
    reference."""
    if spec.base not in LEARNED:
        if request.checkpoint is not None:
            raise TransferError(f"method '{spec.method}' is the classical reference '{spec.base}': it has no "
                                "checkpoint")
        return None
    run = request.run if request.run is not None else default_out([suite], request.profile)
    checkpoint = request.checkpoint or JobPaths.of(run, spec).checkpoint
    if not Path(checkpoint).exists():
        hint = (f"train it with `hrgl-bench run --suite {suite.name} --methods {spec.method} --profile "
                f"{request.profile}` or pass --checkpoint" if request.checkpoint is None else "")
        raise TransferError(f"checkpoint not found: {checkpoint}" + (f"; {hint}" if hint else "")
                            + ("" if request.checkpoint else f" (the job's {CHECKPOINT} in {run})"))
    return checkpoint
