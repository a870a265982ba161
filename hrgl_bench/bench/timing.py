"""The timing loop every throughput benchmark of :mod:`hrgl_bench.bench` shares."""

from __future__ import annotations

import time
from collections.abc import Callable


def timed_loop(step: Callable[[], int], min_seconds: float) -> tuple[int, float]:
    """Call ``step()`` (which returns the units of work it did) until ``min_seconds`` pass: (units, seconds)."""
    done, start = 0, time.perf_counter()
    while True:
        for _ in range(20):
            done += step()
        elapsed = time.perf_counter() - start
        if elapsed >= min_seconds:
            return done, elapsed
