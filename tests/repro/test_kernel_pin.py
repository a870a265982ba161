"""The portable kernel pin: one learned job run under two CPU dispatch levels this machine offers gives the same
episodes with the pin, and other episodes without it (so the pin is what makes them equal).

A second machine cannot be had in a test, but its kernels can: ``ATEN_CPU_CAPABILITY=default`` runs torch's
scalar kernels where this CPU would pick AVX2, and ``MKL_CBWR=AVX2`` / ``COMPATIBLE`` picks MKL's branch, as a
CPU of another vendor or generation would. Each job runs in its own process, as a benchmark job does, so the
test also proves that the pin reaches a process before torch chooses its kernels.
"""

import hashlib
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from hrgl_bench.cpu_kernels import CHOICE_VARIABLE, KernelPinError, kernel_choice
from hrgl_bench.machine import check_kernels
from tests.runner.helpers import child_env

pytestmark = pytest.mark.slow

# A flat-DDQN job with an update every env step: 1,500 steps are the fewest at which the two dispatch levels
# gave different episodes without the pin (700 did not), measured on this project's 2-core AMD EPYC machine.
SUITE = """
[suite]
description = "kernel-pin test: one flat-DDQN job"
map = "urban"
milestone = 0.65
seeds = [0]
[env]
battery_range = [50, 100]
max_steps = 100
action_mask = "return"
[learner]
lr = 1e-4
gamma = 0.95
batch_size = 64
hidden_sizes = [256, 256]
exploration = "boltzmann"
temperature = 0.1
[methods.flat]
"""
# The runner asks for every profile; all four get the same budget, with an update every env step.
BUDGET = """
total_env_steps = 1500
num_envs = 4
eval_every = 1500
eval_episodes = 2
eval_envs = 2
final_episodes = 4
learner = { learning_starts = 64, train_every = 1 }
"""
SUITE += "".join(f"[profiles.{name}]{BUDGET}" for name in ("smoke", "quick", "standard", "paper"))

MACHINES = {
    "scalar torch, MKL's SSE2 branch": {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"},
    "AVX2 torch, MKL's AVX2 branch": {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2"},
}


def _run_job(tmp_path: Path, name: str, kernels: str, machine: dict[str, str]) -> str:
    env = child_env()
    env.update(machine)
    env[CHOICE_VARIABLE] = kernels
    out = tmp_path / name
    done = subprocess.run(
        [sys.executable, "-m", "hrgl_bench.cli", "run", "--suite", str(tmp_path / "pin.toml"), "--profile", "smoke",
         "--workers", "0", "--quiet", "--no-plots", "--run", str(out)],
        env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    (episodes,) = out.glob("*/flat/seed0/episodes.csv")
    return hashlib.sha256(episodes.read_bytes()).hexdigest()


@pytest.mark.parametrize("kernels", ["portable", "native"])
def test_two_dispatch_levels_agree_only_with_the_pin(tmp_path, kernels):
    (tmp_path / "pin.toml").write_text(SUITE)
    with ThreadPoolExecutor(len(MACHINES)) as pool:
        hashes = list(pool.map(lambda item: _run_job(tmp_path, f"{kernels}-{len(item[0])}", kernels, item[1]),
                               MACHINES.items()))
    if kernels == "portable":
        assert hashes[0] == hashes[1], "with the pin, the two dispatch levels gave different episodes"
    else:
        assert hashes[0] != hashes[1], ("without the pin the two dispatch levels gave the same episodes: the test "
                                        "no longer shows that the pin matters (raise the job's budget)")


def test_a_capability_other_than_the_pin_is_refused(monkeypatch):
    monkeypatch.setenv(CHOICE_VARIABLE, "portable")
    check_kernels("AVX2")  # this test process imported hrgl_bench first: the pin holds
    with pytest.raises(KernelPinError, match="torch runs AVX512 kernels"):
        check_kernels("AVX512")
    monkeypatch.setenv(CHOICE_VARIABLE, "native")
    check_kernels("AVX512")  # native: whatever the machine offers


def test_a_bad_choice_names_the_variable(monkeypatch):
    monkeypatch.setenv(CHOICE_VARIABLE, "fast")
    with pytest.raises(KernelPinError, match=f"{CHOICE_VARIABLE}='fast'"):
        kernel_choice()
