"""Field type checks for the method configs built in Python (suite tables are checked the same way on load).

``check_fields(config)`` runs each dataclass field's value through the same coercion the suite loader uses
(:func:`hrgl_bench.methods.coerce_value`): ``batch_size=2.5``, ``hindsight="no"`` or ``hidden_sizes=[256.0]``
raise a :class:`~hrgl_bench.methods.ConfigError` naming the field, and accepted values are normalised (lists
to tuples, ints to floats where a float is declared, numpy scalars to Python's).
"""

from __future__ import annotations

import dataclasses
import typing
from functools import cache

import numpy as np


@cache
def _hints(cls) -> dict[str, object]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def check_fields(config) -> None:
    """Check and normalise every field of the frozen dataclass ``config`` in place (call from __post_init__)."""
    from hrgl_bench.methods import coerce_value

    for name, hint in _hints(type(config)).items():
        value = getattr(config, name)
        if dataclasses.is_dataclass(hint) and isinstance(value, hint):
            continue  # a nested config checked itself when it was built
        if isinstance(value, np.generic):
            value = value.item()
        object.__setattr__(config, name, coerce_value(value, hint, name))
