"""Which CPU kernels the numerical libraries run: pinned, so that the same commit and seeds give the same numbers
on every x86-64 machine.

A learning run amplifies the first differing bit: the same Urban job gave 88.4% final coverage under torch's
AVX2 kernels and 59.4% under its scalar ones. Three libraries pick kernels by the CPU they find:

* **torch's own kernels** (elementwise ops, reductions, Adam's foreach updates) dispatch on ``ATEN_CPU_CAPABILITY``
  (default / avx2 / avx512). Vector width changes the order of reductions, so AVX2 and AVX-512 machines differ.
  Pinned to ``avx2``: every current x86-64 CPU has it (Intel since 2013, AMD since 2015).
* **MKL's GEMM** (every linear layer) picks a code branch per CPU, and per vendor: its documentation says that a
  branch such as ``MKL_CBWR=AVX2`` falls back to automatic dispatch on non-Intel CPUs. Only ``COMPATIBLE`` (SSE2)
  gives the same results on Intel and AMD, so it is pinned to that. It is the pin's main cost (README).
* **oneDNN** (convolutions of the optional ``conv`` encoder) blocks its JIT kernels by ISA and cache size, with no
  reproducibility mode: the pin turns it off in torch, so convolutions go through ATen and MKL like the rest.
* **numpy** dispatches to AVX-512 where it finds it (``X86_V4``); capped at ``X86_V3`` (AVX2).

The kernels are chosen when a library first runs one, so the variables are set when ``hrgl_bench`` is imported,
before numpy or torch is (``pin_cpu_kernels``), and every process that trains checks that they took
(:func:`hrgl_bench.machine.check_kernels`, in a module of its own because it reads numpy's dispatch, and this
one must not import numpy). ``HRGL_BENCH_CPU_KERNELS`` chooses:

* ``portable`` (the default): the pins above;
* ``native``: whatever the machine offers, fastest, and not reproducible across CPUs (the variables the user set
  are left alone).

GPUs: ``hrgl_bench.compute.configure_torch`` turns on ``torch.use_deterministic_algorithms`` for CUDA devices;
results then repeat on the same GPU model and driver, not across GPU models.
"""

from __future__ import annotations

import os

CHOICE_VARIABLE = "HRGL_BENCH_CPU_KERNELS"
"""The environment variable that chooses the kernels: ``portable`` (default) or ``native``."""
CHOICES = ("portable", "native")

PORTABLE_ENVIRONMENT = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "COMPATIBLE",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    # cuBLAS is deterministic only with a fixed workspace (used when --device cuda; harmless on the CPU).
    "CUBLAS_WORKSPACE_CONFIG": ":4096:8",
}
"""What ``portable`` sets. oneDNN is off in torch as well (``check_kernels``); its cap guards other users of it."""

PORTABLE_TORCH_CAPABILITY = "AVX2"
"""What ``torch.backends.cpu.get_cpu_capability()`` reports once the pin took."""


class KernelPinError(RuntimeError):
    """The pinned kernels are not the ones in effect (a library ran before the pin, or the CPU lacks AVX2)."""


def kernel_choice() -> str:
    """The chosen level; a bad value is an error naming the variable."""
    choice = os.environ.get(CHOICE_VARIABLE, "portable").strip().lower() or "portable"
    if choice not in CHOICES:
        raise KernelPinError(f"{CHOICE_VARIABLE}={os.environ[CHOICE_VARIABLE]!r}: expected one of {', '.join(CHOICES)}")
    return choice


def pin_cpu_kernels() -> None:
    """Set the kernel variables of the chosen level (before numpy and torch are imported, to take effect).

    Child processes inherit them, so spawned job workers run the same kernels."""
    if kernel_choice() == "portable":
        os.environ.update(PORTABLE_ENVIRONMENT)
