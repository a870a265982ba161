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
(``check_kernels``). ``HRGL_BENCH_CPU_KERNELS`` chooses:

* ``portable`` (the default): the pins above;
* ``native``: whatever the machine offers, fastest, and not reproducible across CPUs (the variables the user set
  are left alone).

GPUs: ``hrgl_bench.compute.configure_torch`` turns on ``torch.use_deterministic_algorithms`` for CUDA devices;
results then repeat on the same GPU model and driver, not across GPU models.
"""

from __future__ import annotations

import os
import platform
from dataclasses import asdict, dataclass
from importlib import metadata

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


def check_kernels(torch_capability: str) -> None:
    """Raise KernelPinError unless the pinned kernels are in effect (``torch_capability``: what
    ``torch.backends.cpu.get_cpu_capability()`` reports). torch and numpy keep the kernels they found first, so a
    script that ran them before importing hrgl_bench gets this error instead of other numbers."""
    if kernel_choice() != "portable":
        return
    if torch_capability != PORTABLE_TORCH_CAPABILITY:
        raise KernelPinError(
            f"torch runs {torch_capability} kernels, not the pinned {PORTABLE_TORCH_CAPABILITY}: import hrgl_bench "
            f"before torch (or set ATEN_CPU_CAPABILITY=avx2), or on a CPU without AVX2 set {CHOICE_VARIABLE}=native "
            "(results then differ from other machines')")
    if numpy_dispatch() == "X86_V4":
        raise KernelPinError("numpy dispatches AVX-512 (X86_V4) kernels: import hrgl_bench before numpy, "
                             "or set NPY_DISABLE_CPU_FEATURES='X86_V4 AVX512_ICL AVX512_SPR'")


def numpy_dispatch() -> str:
    """The widest numpy dispatch level in effect (X86_V4, X86_V3, X86_V2 or baseline)."""
    from numpy._core._multiarray_umath import __cpu_features__  # numpy >= 2: the features dispatch may use

    return next((name for name in ("X86_V4", "X86_V3", "X86_V2") if __cpu_features__.get(name)), "baseline")


@dataclass(frozen=True)
class MachineRecord:
    """Where a job ran: enough to tell whether two jobs' numbers may differ by set-up alone."""

    cpu_model: str
    cpu_isa: str
    """The vector extensions the CPU has, of those that decide kernels (e.g. ``avx2 fma avx512f``)."""
    kernels: str
    """``portable`` or ``native`` (``HRGL_BENCH_CPU_KERNELS``)."""
    torch_capability: str
    mkl_cbwr: str
    numpy_dispatch: str
    python: str
    torch: str
    numpy: str
    mujoco: str
    device: str

    def setup_key(self) -> tuple[str, ...]:
        """What must agree for two jobs to give the same numbers: with the portable pin the CPU model drops out."""
        versions = (self.kernels, self.python, self.torch, self.numpy, self.mujoco, self.device)
        if self.kernels == "portable" and self.device == "cpu":
            return versions
        return (*versions, self.cpu_model, self.torch_capability, self.numpy_dispatch)

    def to_dict(self) -> dict[str, str]:
        return asdict(self)


_DECIDING_FLAGS = ("sse4_2", "avx", "fma", "avx2", "avx512f", "avx512_bf16", "amx_tile")


def cpu_info() -> tuple[str, str]:
    """(model name, the vector extensions that decide kernels) from /proc/cpuinfo; the platform's words elsewhere."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                key, _, value = line.partition(":")
                fields.setdefault(key.strip(), value.strip())
                if "model name" in fields and "flags" in fields:
                    break
    except OSError:
        pass
    have = set(fields.get("flags", "").split())
    model = fields.get("model name") or platform.processor() or platform.machine()
    return model, " ".join(flag for flag in _DECIDING_FLAGS if flag in have)


def machine_record(torch_capability: str, device: str = "cpu") -> MachineRecord:
    """The record of this process (``torch_capability`` as torch reports it; ``device``: the learners' device)."""
    model, isa = cpu_info()
    return MachineRecord(
        cpu_model=model, cpu_isa=isa, kernels=kernel_choice(), torch_capability=torch_capability,
        mkl_cbwr=os.environ.get("MKL_CBWR", "AUTO"), numpy_dispatch=numpy_dispatch(),
        python=platform.python_version(), torch=metadata.version("torch"), numpy=metadata.version("numpy"),
        mujoco=metadata.version("mujoco"), device=device)
