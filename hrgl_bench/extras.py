"""The optional extras (``pip install 'hrgl-bench[EXTRA]'``): what each provides, and the one way to load code that
needs one.

Every module of the package imports what it uses at its top. A module that needs an extra's library (the SB3
agent, the Ray executor) is therefore loaded only when it is used, through :func:`load_extra`, so that the rest
runs without the extra, and a missing library is one line naming the extra to install, never a traceback.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Extra:
    """An optional dependency group of ``pyproject.toml``."""

    libraries: tuple[str, ...]
    """The top-level modules it installs (those a missing-library error can name)."""
    purpose: str


EXTRAS: dict[str, Extra] = {
    "sb3": Extra(("stable_baselines3", "sb3_contrib"), "the sb3 method and the SB3 VecEnv adapter"),
    "ray": Extra(("ray",), "--executor ray"),
    "video": Extra(("imageio_ffmpeg",), "writing and reading MP4 videos"),
    "bench": Extra(("minigrid",), "the MiniGrid reference of `bench env`"),
}
"""Every extra some code loads through :func:`load_extra` (``pyproject.toml``'s ``[project.optional-dependencies]``,
less ``dev``)."""


class MissingExtraError(ImportError):
    """A library of an optional extra is not installed; the message is one line naming the extra."""


def install_hint(extra: str) -> str:
    return f"pip install 'hrgl-bench[{extra}]'"


def missing_extra(extra: str, library: str, needed_by: str | None = None) -> MissingExtraError:
    """The one-line error for ``library`` of ``extra`` missing, for ``needed_by`` (default: the extra's purpose)."""
    return MissingExtraError(f"{needed_by or EXTRAS[extra].purpose}: {library} is not installed; it comes with the "
                             f"{extra} extra: {install_hint(extra)}")


def load_extra(extra: str, target: str) -> Any:
    """The module ``"pkg.module"`` or its attribute ``"pkg.module:name"``: code that needs ``extra``'s libraries,
    imported now. MissingExtraError (one line) when one of them is missing."""
    spec = EXTRAS[extra]
    module_name, _, attribute = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except MissingExtraError:
        raise
    except ImportError as exc:
        missing = (exc.name or "").partition(".")[0]
        if missing not in spec.libraries:
            raise
        raise missing_extra(extra, missing) from None
    return getattr(module, attribute) if attribute else module
