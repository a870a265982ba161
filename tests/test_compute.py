"""Torch's process set-up (hrgl_bench.compute): threads, flushed subnormals and the device choice."""

from __future__ import annotations

import pytest
import torch

from hrgl_bench.compute import configure_torch, resolve_device
from hrgl_bench.runner.executor import _set_up_torch


@pytest.fixture(autouse=True)
def _restore_torch():
    previous = torch.get_num_threads()
    yield
    torch.set_num_threads(previous)
    torch.set_flush_denormal(False)


def test_configure_torch_defaults_to_one_thread():
    assert configure_torch() == 1
    with pytest.raises(ValueError, match="thread count must be >= 1"):
        configure_torch(0)


def _subnormal_count(t: torch.Tensor) -> int:
    return int(((t != 0) & (t.abs() < torch.finfo(torch.float32).tiny)).sum())


@pytest.mark.parametrize("flush", [False, True])
def test_configure_torch_flushes_the_subnormal_adam_moments_of_dead_inputs(flush):
    """An input that is nonzero once and then always zero leaves its weights' first Adam moment m decaying by
    beta1 = 0.9 per update: from |m| ~ 1e-2 it crosses float32's smallest normal (1.18e-38) after
    ln(1e-2 / 1.18e-38) / ln(1 / 0.9) ~ 790 updates and reaches zero only after ~960. At 850 updates the moments
    are subnormal, unless the process flushes them (what configure_torch sets for every job)."""
    configure_torch(1)
    torch.set_flush_denormal(flush)
    layer = torch.nn.Linear(4, 8)
    optimizer = torch.optim.Adam(layer.parameters(), lr=1e-3, fused=True)
    live = torch.ones(16, 4)
    dead = torch.cat([torch.zeros(16, 1), torch.ones(16, 3)], dim=1)
    for step in range(850):
        optimizer.zero_grad()
        layer(live if step == 0 else dead).pow(2).mean().backward()
        optimizer.step()
    moment = optimizer.state[layer.weight]["exp_avg"][:, 0]
    assert (_subnormal_count(moment) == 0) == flush
    assert (torch.tensor([1e-39]) * 1.0).item() == (0.0 if flush else pytest.approx(1e-39, rel=1e-3))


def test_every_job_process_flushes_subnormals():
    torch.set_flush_denormal(False)
    machine = _set_up_torch(1, "cpu")
    assert (torch.tensor([1e-39]) * 1.0).item() == 0.0
    assert machine["kernels"] == "portable" and machine["torch_capability"] == "AVX2"
    assert not torch.backends.mkldnn.enabled  # the pin turns oneDNN off
    torch.backends.mkldnn.enabled = True


def test_devices_resolve_and_bad_ones_are_named():
    assert resolve_device("cpu") == "cpu"
    assert resolve_device("auto") == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="device must be one of auto, cpu, cuda, got 'tpu'"):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="torch sees no CUDA GPU"):
            resolve_device("cuda")
