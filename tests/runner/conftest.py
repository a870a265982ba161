"""A smoke run of two suites x all methods x 2 seeds, shared by the runner's end-to-end tests."""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.runner.helpers import cli


@dataclass
class SmokeRun:
    out: Path
    proc: subprocess.CompletedProcess


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> SmokeRun:
    out = tmp_path_factory.mktemp("smoke") / "run"
    proc = cli("run", "--suite", "urban,mahan", "--profile", "smoke", "--seeds", "2", "--workers", "2", "--quiet",
               "--run", str(out))
    return SmokeRun(out, proc)
