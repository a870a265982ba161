"""The optional extras: every one named in the code is an extra of pyproject.toml, a missing library is one line
naming the extra, and an unrelated ImportError is not disguised as one."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from hrgl_bench.extras import EXTRAS, MissingExtraError, load_extra
from tests.helpers import error_without

ROOT = Path(__file__).resolve().parents[1]


def _pyproject_extras() -> dict[str, list[str]]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]


def test_every_extra_is_one_of_pyproject_and_installs_its_libraries():
    declared = _pyproject_extras()
    for name, extra in EXTRAS.items():
        assert name in declared, name
        # The distribution names pip installs, against the modules the code imports (sb3-contrib -> sb3_contrib).
        distributions = {req.split(">")[0].split("=")[0].strip().replace("-", "_").lower() for req in declared[name]}
        for library in extra.libraries:
            assert library in distributions, (name, library, distributions)


def test_a_missing_library_is_one_line_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    monkeypatch.delitem(sys.modules, "hrgl_bench.runner.ray_executor", raising=False)
    with pytest.raises(MissingExtraError) as info:
        load_extra("ray", "hrgl_bench.runner.ray_executor:RayExecutor")
    assert str(info.value) == ("--executor ray: ray is not installed; it comes with the ray extra: "
                               "pip install 'hrgl-bench[ray]'")


def test_an_import_error_of_another_library_is_not_called_a_missing_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "numpy_that_is_not_there", None)
    with pytest.raises(ImportError) as info:
        load_extra("ray", "numpy_that_is_not_there")
    assert not isinstance(info.value, MissingExtraError)


def test_the_ray_executor_without_ray_is_refused_in_one_line():
    message = error_without("ray", "from hrgl_bench.runner.executor import make_executor\nmake_executor('ray', 1)")
    assert message == "--executor ray: ray is not installed; it comes with the ray extra: pip install 'hrgl-bench[ray]'"


def test_bench_sb3_without_the_extra_exits_3_with_one_line():
    script = ("import sys\nsys.modules['stable_baselines3'] = None\n"
              "from hrgl_bench.cli import main\nsys.exit(main(['bench', 'sb3', '--maps', 'urban']))\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 3, out.stderr
    assert out.stderr.strip().splitlines() == [
        "hrgl-bench bench: hrgl_bench.integrations.sb3: stable_baselines3 is not installed; it comes with the sb3 "
        "extra: pip install 'hrgl-bench[sb3]'"]
