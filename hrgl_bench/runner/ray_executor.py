"""Jobs as Ray tasks (``--executor ray``, the ``ray`` extra): :class:`RayExecutor`, loaded by
:func:`hrgl_bench.runner.executor.make_executor` only when asked for."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from typing import Any

import ray
from ray.util.queue import Empty, Queue

from hrgl_bench.runner.executor import POLL_S, Event, JobFinished, JobResult, JobTask, execute_job


def _ray_entry(task: JobTask, queue) -> JobResult:
    """A job on a Ray worker; progress goes through a Ray queue to the driver."""
    def emit(event: Event) -> None:
        queue.put_nowait(event)

    return execute_job(task, emit)


class RayExecutor:
    """Jobs as Ray tasks, one CPU (``threads``) each.

    With ``RAY_ADDRESS`` set (or ``address`` given), it joins that cluster; otherwise it starts a local
    Ray instance with ``local_cpus`` CPUs. The output directory must be on a filesystem every node sees.
    """

    def __init__(self, local_cpus: int, threads: int = 1, address: str | None = None):
        self.local_cpus = max(1, local_cpus)
        self.threads = threads
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        self._stop = False

    def stop_submitting(self) -> None:
        self._stop = True

    def _init(self):
        if ray.is_initialized():
            return ray, False
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        if self.address:
            ray.init(address=self.address, log_to_driver=False)
        else:
            ray.init(num_cpus=self.local_cpus, include_dashboard=False, log_to_driver=False)
        return ray, True

    def run(self, tasks: Iterable[JobTask]) -> Iterator[Event]:
        ray, started = self._init()
        queue = Queue()
        remote = ray.remote(num_cpus=self.threads, max_retries=0)(_ray_entry)
        refs: dict[Any, JobTask] = {}
        try:
            for task in tasks:
                refs[remote.remote(task, queue)] = task
            while refs:
                done, _ = ray.wait(list(refs), num_returns=1, timeout=POLL_S)
                yield from self._progress(queue, Empty)
                for ref in done:
                    task = refs.pop(ref)
                    yield from self._progress(queue, Empty)
                    yield JobFinished(self._result(ray, ref, task))
                if self._stop:
                    for ref in refs:
                        ray.cancel(ref)
        finally:
            for ref in refs:
                ray.cancel(ref, force=True)
            queue.shutdown()
            if started:
                ray.shutdown()

    @staticmethod
    def _progress(queue, empty) -> Iterator[Event]:
        while True:
            try:
                yield queue.get_nowait()
            except empty:
                return

    @staticmethod
    def _result(ray, ref, task: JobTask) -> JobResult:
        try:
            return ray.get(ref)
        except ray.exceptions.TaskCancelledError:
            return JobResult(task.job_id, "failed", message="cancelled")
        except ray.exceptions.RayError as exc:
            return JobResult(task.job_id, "failed", message=f"Ray task failed: {exc}")
