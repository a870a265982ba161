"""Running the command line from the runner's tests."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("RAY_ADDRESS", None)  # tests use a local Ray instance, never a cluster from the environment
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def cli(*args: str, cwd: Path = ROOT, timeout: float = 240) -> subprocess.CompletedProcess:
    """``hrgl-bench ARGS`` in a fresh interpreter, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "hrgl_bench.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=child_env())


def start_cli(*args: str, stderr_path: Path, new_session: bool = False) -> subprocess.Popen:
    """``hrgl-bench ARGS`` in the background, its stderr (the log lines) to ``stderr_path``."""
    return subprocess.Popen([sys.executable, "-m", "hrgl_bench.cli", *args], cwd=ROOT, env=child_env(),
                            stdout=subprocess.DEVNULL, stderr=open(stderr_path, "w"),  # noqa: SIM115
                            start_new_session=new_session)


def complete_markers(out: Path) -> dict[Path, tuple[int, bytes]]:
    """Every completion marker under ``out`` with its mtime and content."""
    return {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.glob("*/*/seed*/COMPLETE")}


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


def pid_gone(pid: int) -> bool:
    """True when ``pid`` no longer runs (gone, or a zombie waiting to be reaped)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return True
    return state in ("Z", "X")


def worker_pids(log: str) -> set[int]:
    """Worker pids from the log lines ``start <job> (pid N)``."""
    pids = set()
    for line in log.splitlines():
        if " start " in line and "(pid " in line:
            pids.add(int(line.rsplit("(pid ", 1)[1].rstrip(")")))
    return pids
