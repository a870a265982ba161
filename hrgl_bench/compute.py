"""Torch's process set-up: the one place torch is configured, used by every process that trains, evaluates
or benchmarks (jobs, workers, transfer, benchmarks), and the choice of device."""

from __future__ import annotations

import torch

from hrgl_bench.cpu_kernels import kernel_choice
from hrgl_bench.machine import check_kernels
from hrgl_bench.machine import machine_record as cpu_machine_record

DEVICES: tuple[str, ...] = ("auto", "cpu", "cuda")


def configure_torch(threads: int | None = None, device: str = "cpu") -> int:
    """Sets up torch for a training or benchmark process and returns the intra-op thread count in effect.

    CPU kernels: the portable pin of :mod:`hrgl_bench.cpu_kernels` must be in effect (KernelPinError otherwise),
    and oneDNN is turned off under it. On a CUDA ``device`` deterministic algorithms are required, so a rerun on
    the same GPU model repeats; across GPU models results may differ.

    Threads (default 1): benchmark runs are many small-batch jobs side by side; one thread each avoids
    oversubscribing the cores, and fixing the count keeps CPU reductions, hence results, reproducible.

    Subnormal floats flush to zero: Adam's first moment of a weight whose gradient stays zero (a dead ReLU
    unit, an input cell that is always empty) decays by beta1 per update into the subnormal range after
    ~800 updates, and on x86 every operation on a subnormal is microcoded. Measured on the low level of
    HRL after 8,000 Urban env steps: 86,000 subnormal moments, and an update of 5.8 ms against 3.7 ms once
    they were flushed. The flushed values are below 1.2e-38, far under anything that moves a float32 weight.
    """
    count = 1 if threads is None else int(threads)
    if count < 1:
        raise ValueError(f"thread count must be >= 1, got {count}")
    torch.set_num_threads(count)
    torch.set_flush_denormal(True)  # False (and a no-op) on a CPU without FTZ/DAZ
    check_kernels(torch.backends.cpu.get_cpu_capability())
    if kernel_choice() == "portable":
        torch.backends.mkldnn.enabled = False  # oneDNN has no reproducible mode (see hrgl_bench.cpu_kernels)
    if device.startswith("cuda"):
        torch.use_deterministic_algorithms(True)  # with CUBLAS_WORKSPACE_CONFIG, set by the pin
    return torch.get_num_threads()


def machine_record(device: str = "cpu") -> dict[str, str]:
    """Where this process runs (CPU, kernels in effect, package versions, device), for a job's final.json."""
    return cpu_machine_record(torch.backends.cpu.get_cpu_capability(), device).to_dict()


def resolve_device(name: str) -> str:
    """``auto`` -> ``cuda`` where torch sees a GPU, else ``cpu``; ``cuda`` without one is an error."""
    if name not in DEVICES:
        raise ValueError(f"device must be one of {', '.join(DEVICES)}, got {name!r}")
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' was asked for, but torch sees no CUDA GPU (this torch build: "
                         f"{torch.__version__}); use --device cpu or auto")
    return name
