"""What a process runs on: the check that the kernel pin of :mod:`hrgl_bench.cpu_kernels` took, and the machine
record every job writes.

Apart from :mod:`hrgl_bench.cpu_kernels` because it imports numpy, which the pin must precede: importing this
module runs ``hrgl_bench/__init__`` (the pin) first.
"""

from __future__ import annotations

import os
import platform
from dataclasses import asdict, dataclass
from importlib import metadata

from numpy._core._multiarray_umath import __cpu_features__  # numpy >= 2: the features its dispatch may use

from hrgl_bench.cpu_kernels import CHOICE_VARIABLE, PORTABLE_TORCH_CAPABILITY, KernelPinError, kernel_choice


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
