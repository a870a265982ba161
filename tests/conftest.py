"""Fixtures for the whole suite."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _subnormals_restored():
    """A job run in the test process (``configure_torch``) flushes subnormal floats to zero for the rest of
    that process, as a training process should; the tests after it need IEEE floats back (hypothesis refuses
    to draw floats without subnormals)."""
    yield
    torch.set_flush_denormal(False)
