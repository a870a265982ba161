"""Fixtures for the whole suite."""

# hrgl_bench first: it pins the CPU kernels (hrgl_bench/cpu_kernels.py) before numpy and torch choose theirs, as a
# user's script must. Imported after them, the in-process jobs stop with KernelPinError on an AVX-512 machine.
import hrgl_bench  # noqa: F401, I001

import pytest
import torch


@pytest.fixture(autouse=True)
def _subnormals_restored():
    """A job run in the test process (``configure_torch``) flushes subnormal floats to zero for the rest of
    that process, as a training process should; the tests after it need IEEE floats back (hypothesis refuses
    to draw floats without subnormals)."""
    yield
    torch.set_flush_denormal(False)
