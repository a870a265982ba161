"""Where jobs run: in this process, in a pool of local worker processes, or on a Ray cluster.

Every executor runs :func:`execute_job` on a :class:`JobTask` and streams :class:`JobStarted`,
:class:`JobProgress` and :class:`JobFinished` events back. The job itself writes its directory (so on a
cluster the results land in the shared output directory from whichever node ran it); the driver only
schedules, shows progress and builds the report. The local pool also runs plain function calls
(:func:`map_in_workers`), so the transfer's evaluations and renders run in the same workers as the jobs.

Local workers are started with ``spawn`` (no forked copies of the driver's threads or torch state),
ignore SIGINT (the driver decides what an interrupt means and kills them), and exit when the driver dies,
even mid-job, so a SIGKILLed run leaves no orphan still writing into the output directory.
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing as mp
import os
import signal
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any, Protocol

import torch

from hrgl_bench import storage
from hrgl_bench.compute import configure_torch, machine_record
from hrgl_bench.experiment.job import JobSpec
from hrgl_bench.extras import load_extra
from hrgl_bench.runner import results as res

DEFAULT_JOB_FUNCTION = "hrgl_bench.experiment.job:run_job"
POLL_S = 0.2


@dataclass(frozen=True)
class JobTask:
    spec: JobSpec
    job_dir: str
    origin: dict[str, Any]
    """Package version and git commit of the driver, recorded in the job's config."""
    job_function: str = DEFAULT_JOB_FUNCTION
    """``module:function`` with run_job's signature; tests swap in one that raises."""
    threads: int = 1
    """torch threads of the job."""
    device: str = "cpu"
    """torch device of the job's learners (already resolved from ``auto``)."""

    @property
    def job_id(self) -> str:
        return self.spec.job_id


@dataclass(frozen=True)
class JobStarted:
    job_id: str
    where: str


@dataclass(frozen=True)
class JobProgress:
    job_id: str
    env_steps: int
    total_env_steps: int
    metrics: dict[str, float]
    phase: str = "training"
    """``training`` (a learning-curve point), or ``pretraining``: the suite's shared low level, trained once by the
    first hierarchical job that needs it (the others wait for it and load it)."""


@dataclass(frozen=True)
class JobResult:
    job_id: str
    status: str
    """'complete', 'failed' (the job raised; traceback in error.json) or 'unwritable' (output location)."""
    wall_time: float = 0.0
    final: dict[str, float] = field(default_factory=dict)
    message: str = ""


@dataclass(frozen=True)
class JobFinished:
    result: JobResult


Event = JobStarted | JobProgress | JobFinished
Emit = Callable[[Event], None]


def _resolve(dotted: str) -> Callable:
    module, _, name = dotted.partition(":")
    return getattr(importlib.import_module(module), name)


def _set_up_torch(threads: int, device: str) -> dict[str, str]:
    """torch's threads and pinned kernels for this worker; returns where the job runs (for its final.json)."""
    configure_torch(threads, device)
    # A reused worker has set it already; the first setting stays.
    with contextlib.suppress(RuntimeError):
        torch.set_num_interop_threads(threads)
    return machine_record(device)


def execute_job(task: JobTask, emit: Emit) -> JobResult:
    """Run one job and write its directory; never raises for a job's own error."""
    spec = task.spec
    paths = res.JobPaths(Path(task.job_dir))
    start = time.perf_counter()
    emit(JobStarted(task.job_id, f"pid {os.getpid()}"))
    try:
        res.clear_job(paths)
        res.write_job_config(paths, spec, {**task.origin, "device": task.device})
    except OSError as exc:
        return JobResult(task.job_id, "unwritable", message=f"{paths.root}: {exc.strerror or exc}")
    try:
        machine = _set_up_torch(task.threads, task.device)
        job = _resolve(task.job_function)
        total = spec.train.total_env_steps

        def on_point(point) -> None:
            emit(JobProgress(task.job_id, point.env_steps, total, dict(point.metrics)))

        def on_pretrain(done: int, steps: int) -> None:
            emit(JobProgress(task.job_id, done, steps, {}, phase="pretraining"))

        checkpoint = paths.checkpoint
        outcome = job(spec, checkpoint, on_point, device=task.device, on_pretrain=on_pretrain)
        res.write_job_outcome(paths, spec, outcome, machine)
    except Exception as exc:  # a job's failure is data: record it and let the other jobs go on
        trace = traceback.format_exc()
        if storage.is_write_error(exc):
            return JobResult(task.job_id, "unwritable", time.perf_counter() - start,
                             message=f"{paths.root}: {exc.strerror or exc}")
        try:
            res.write_job_failure(paths, exc, trace)
        except OSError as write_exc:
            return JobResult(task.job_id, "unwritable", time.perf_counter() - start,
                             message=f"{paths.root}: {write_exc.strerror or write_exc}")
        return JobResult(task.job_id, "failed", time.perf_counter() - start, message=f"{type(exc).__name__}: {exc}")
    return JobResult(task.job_id, "complete", time.perf_counter() - start, final=dict(outcome.final))


class Executor(Protocol):
    def run(self, tasks: Iterable[JobTask]) -> Iterator[Event]:
        """Run the tasks; yields events until every task has finished. Closing the iterator stops them."""
        ...

    def stop_submitting(self) -> None:
        """Start no further tasks (after a full disk); running ones finish."""
        ...


class InlineExecutor:
    """Jobs one after another in this process (``--workers 0``): for debugging and tests."""

    def __init__(self) -> None:
        self._stop = False

    def stop_submitting(self) -> None:
        self._stop = True

    def run(self, tasks: Iterable[JobTask]) -> Iterator[Event]:
        for task in tasks:
            if self._stop:
                return
            pending: list[Event] = []
            result = execute_job(task, pending.append)
            yield from pending
            yield JobFinished(result)


# --- local process pool ---------------------------------------------------------------------------------------


def _exit_with_parent() -> None:
    """Kill this worker the moment the driver dies, even in the middle of a job."""
    parent = mp.parent_process()
    if parent is None:
        return

    def watch() -> None:
        parent.join()
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


Execute = Callable[[Any, Emit], Any]
"""What a worker does with a task: :func:`execute_job` for a :class:`JobTask`, :func:`_execute_call` for a
:class:`Call`; the task needs a ``job_id``, which the pool gives a task lost with its worker."""


def _worker_main(conn: Connection, execute: Execute = execute_job) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        result = execute(task, conn.send)
        conn.send(JobFinished(result))


@dataclass
class _Worker:
    process: Any
    conn: Connection
    task: JobTask | None = None


class LocalExecutor:
    """``workers`` long-lived processes; a worker that dies fails its job and is replaced."""

    def __init__(self, workers: int, execute: Execute = execute_job):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers
        self._execute = execute
        self._ctx = mp.get_context("spawn")
        self._stop = False

    def stop_submitting(self) -> None:
        self._stop = True

    def _start_worker(self) -> _Worker:
        parent_end, child_end = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=_worker_main, args=(child_end, self._execute), name="hrgl-bench-worker",
                                    daemon=True)
        process.start()
        child_end.close()
        return _Worker(process, parent_end)

    def run(self, tasks: Iterable[JobTask]) -> Iterator[Event]:
        pending = deque(tasks)
        pool: list[_Worker] = []
        try:
            pool = [self._start_worker() for _ in range(min(self.workers, len(pending)))]
            while True:
                self._assign(pool, pending)
                busy = [w for w in pool if w.task is not None]
                if not busy:
                    return
                yield from self._collect(pool, busy)
        finally:
            self._shutdown(pool)

    def _assign(self, pool: list[_Worker], pending: deque[JobTask]) -> None:
        for worker in pool:
            if worker.task is None and pending and not self._stop:
                worker.task = pending.popleft()
                worker.conn.send(worker.task)

    def _collect(self, pool: list[_Worker], busy: list[_Worker]) -> Iterator[Event]:
        by_handle = {w.conn: w for w in busy} | {w.process.sentinel: w for w in busy}
        ready: list[_Worker] = []
        for handle in wait(list(by_handle), timeout=POLL_S):
            if by_handle[handle] not in ready:
                ready.append(by_handle[handle])
        for worker in ready:
            # Events the worker sent before it died still count; only then is its job lost.
            yield from self._drain(worker)
            if worker.task is not None and not worker.process.is_alive():
                yield self._lost(pool, worker)

    def _drain(self, worker: _Worker) -> Iterator[Event]:
        try:
            while worker.conn.poll():
                event = worker.conn.recv()
                if isinstance(event, JobFinished):
                    worker.task = None
                yield event
                if worker.task is None:
                    return
        except (EOFError, OSError):
            return  # the process died: the caller sees it is no longer alive

    def _lost(self, pool: list[_Worker], worker: _Worker) -> JobFinished:
        task = worker.task
        assert task is not None
        worker.process.join(timeout=1)
        code = worker.process.exitcode
        pool[pool.index(worker)] = self._start_worker()
        return JobFinished(JobResult(task.job_id, "failed", message=f"worker process died (exit code {code})"))

    def _shutdown(self, pool: list[_Worker]) -> None:
        for worker in pool:
            if worker.task is None and worker.process.is_alive():
                with contextlib.suppress(OSError):
                    worker.conn.send(None)
        for worker in pool:
            if worker.task is not None:
                worker.process.kill()  # interrupted mid-job: its directory stays partial and reruns
            worker.process.join(timeout=5)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join(timeout=5)
            worker.conn.close()


# --- any function over a list, in the same pool ----------------------------------------------------------------


@dataclass(frozen=True)
class Call:
    """``function(item)`` as a task of the local pool (the transfer's evaluations and renders); ``index`` is the
    item's place in the caller's list."""

    function: Callable[[Any], Any]
    item: Any
    index: int
    threads: int = 1
    """torch threads of the worker, as a job's."""

    @property
    def job_id(self) -> str:
        return f"item {self.index}"


@dataclass(frozen=True)
class CallResult:
    index: int
    value: Any = None
    error: Exception | None = None
    """What the call raised, sent back to be raised in the driver."""


def _execute_call(call: Call, emit: Emit) -> CallResult:
    _set_up_torch(call.threads, "cpu")
    try:
        return CallResult(call.index, call.function(call.item))
    except Exception as exc:  # the driver re-raises it: a call's error is the caller's, not the pool's
        return CallResult(call.index, error=exc)


def map_in_workers(function: Callable[[Any], Any], items: list, workers: int,
                   on_done: Callable[[Any], None] | None = None) -> list:
    """``function`` over ``items`` in ``workers`` processes of the local pool (0: in this process), results in item
    order; ``on_done`` sees each result as it finishes. The first exception of a call is raised here, and the
    workers are then stopped."""
    results: list = [None] * len(items)
    if workers == 0:
        for i, item in enumerate(items):
            results[i] = function(item)
            if on_done is not None:
                on_done(results[i])
        return results
    events = LocalExecutor(workers, _execute_call).run(Call(function, item, i) for i, item in enumerate(items))
    with contextlib.closing(events):
        for event in events:
            if not isinstance(event, JobFinished):
                continue
            outcome = event.result
            if isinstance(outcome, JobResult):  # the worker died with the call
                raise RuntimeError(f"{outcome.job_id} of {len(items)}: {outcome.message}")
            if outcome.error is not None:
                raise outcome.error
            results[outcome.index] = outcome.value
            if on_done is not None:
                on_done(outcome.value)
    return results


def make_executor(kind: str, workers: int, threads: int = 1) -> Executor:
    if kind == "local":
        return InlineExecutor() if workers == 0 else LocalExecutor(workers)
    if kind == "ray":
        ray_executor = load_extra("ray", "hrgl_bench.runner.ray_executor:RayExecutor")
        return ray_executor(local_cpus=workers or 1, threads=threads)
    raise ValueError(f"unknown executor '{kind}' (valid: local, ray)")
