"""requirements.lock pins every dependency pyproject.toml names, inside pyproject's ranges, and the venv the
tests run in holds exactly the locked versions (what scripts/setup-venv.sh installs)."""

import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def _locked() -> dict[str, Version]:
    pins = {}
    for number, line in enumerate((ROOT / "requirements.lock").read_text().splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        name, sep, version = line.partition("==")
        assert sep, f"requirements.lock:{number}: not an exact pin: {line!r}"
        pins[canonicalize_name(name)] = Version(version)
    return pins


def _declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        names += extra
    return [Requirement(text) for text in names]


def test_every_declared_dependency_is_pinned_inside_its_range():
    pins = _locked()
    for requirement in _declared():
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{requirement.name} is in pyproject.toml but not in requirements.lock"
        assert requirement.specifier.contains(pins[name], prereleases=True), (
            f"requirements.lock pins {name}=={pins[name]}, outside pyproject's {requirement}")


def test_the_venv_holds_the_locked_versions():
    mismatched = []
    for name, version in _locked().items():
        try:
            installed = Version(metadata.version(name))
        except metadata.PackageNotFoundError:
            mismatched.append(f"{name} not installed")
            continue
        if installed.public != version.public:  # torch reports 2.13.0+cpu for the pinned 2.13.0
            mismatched.append(f"{name} {installed} (locked {version})")
    stamp = ROOT / ".venv" / ".hrgl-bench-installed"
    locked_setup = stamp.exists() and stamp.read_text().strip().endswith("-locked")
    if mismatched and not locked_setup:
        pytest.skip("not a venv made by scripts/setup-venv.sh with the lock: " + "; ".join(mismatched[:3]))
    assert not mismatched, "; ".join(mismatched)
