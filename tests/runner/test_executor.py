"""The local pool running plain calls (map_in_workers): item order, errors raised in the driver, lost workers."""

import os
import time

import pytest

from hrgl_bench.runner.executor import map_in_workers


class CallFailed(ValueError):
    """The error a call raises on purpose."""


def pid_after(delay: float) -> tuple[float, int]:
    time.sleep(delay)
    return delay, os.getpid()


def fail_on_two(item: int) -> int:
    if item == 2:
        raise CallFailed(f"item {item} refused")
    return item


def die(item: int) -> int:
    os._exit(3)  # the worker process dies without a word, as after an OOM kill


def test_results_come_back_in_item_order_from_worker_processes():
    delays = [0.3, 0.0, 0.1]
    seen = []
    results = map_in_workers(pid_after, delays, 2, seen.append)
    assert [d for d, _ in results] == delays
    assert all(pid != os.getpid() for _, pid in results)
    assert sorted(seen) == sorted(results)  # on_done sees each result once (in the order they finish)


def test_no_workers_runs_in_this_process():
    seen = []
    assert map_in_workers(pid_after, [0.0, 0.0], 0, seen.append) == [(0.0, os.getpid())] * 2
    assert len(seen) == 2


def test_a_calls_error_is_raised_in_the_driver():
    with pytest.raises(CallFailed, match="item 2 refused"):
        map_in_workers(fail_on_two, [0, 1, 2, 3], 1)


def test_a_lost_worker_fails_the_map():
    with pytest.raises(RuntimeError, match="worker process died \\(exit code 3\\)"):
        map_in_workers(die, [0], 1)
