"""Job functions for the fault tests: the real job, except for the flat method, which fails."""

from __future__ import annotations

import os

from hrgl_bench.experiment.job import run_job


class InjectedFault(RuntimeError):
    """The failure a test asked for."""


def run_job_raising_for_flat(spec, checkpoint_path=None, on_point=None, device="cpu", on_pretrain=None):
    if spec.method == "flat":
        raise InjectedFault(f"injected failure in {spec.job_id}")
    return run_job(spec, checkpoint_path, on_point, on_pretrain=on_pretrain)


def run_job_exiting_for_flat(spec, checkpoint_path=None, on_point=None, device="cpu", on_pretrain=None):
    if spec.method == "flat":
        os._exit(3)  # the worker process dies without a word, as after an OOM kill
    return run_job(spec, checkpoint_path, on_point, on_pretrain=on_pretrain)
