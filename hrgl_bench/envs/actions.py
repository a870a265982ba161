"""The one check of discrete actions at the environment boundary, for every env (single, vector, MuJoCo).

Actions arrive as Python ints, numpy scalars of any integer or float dtype, 0-d arrays, or batches. Each is
converted exactly once, here, to a Python int (one env) or an int64 array (a batch) after its *value* has been
checked, so a ``np.uint8(5)`` is the action 5 (land), never an index that overflows when the core adds it to a
cell number, and a ``np.float32(2.0)`` is 2 while ``2.5``, NaN, infinities and booleans are refused with a
one-line message naming the value.
"""

from __future__ import annotations

import math
import numbers

import numpy as np


def _space(num_actions: int) -> str:
    return f"Discrete({num_actions})"


def check_discrete_action(action, num_actions: int) -> int:
    """One env's action as a Python int in ``[0, num_actions)``; ``ValueError`` otherwise."""
    if type(action) is int and 0 <= action < num_actions:
        # The common case first (bools are not ``int`` by type): one test instead of the chain below.
        return action
    if isinstance(action, np.ndarray):
        if action.shape not in ((), (1,)):
            raise ValueError(f"expected one action, got an array of shape {action.shape}")
        if action.dtype.kind not in "iuf":
            raise ValueError(f"action {action!r} is outside the action space {_space(num_actions)}: dtype "
                             f"{action.dtype}")
        action = action.reshape(()).item()
    if isinstance(action, bool | np.bool_):
        raise ValueError(f"action {action!r} is outside the action space {_space(num_actions)}: a bool")
    if isinstance(action, numbers.Integral):
        value = int(action)
    elif isinstance(action, numbers.Real):
        number = float(action)
        if not math.isfinite(number) or number != math.floor(number):
            raise ValueError(f"action {action!r} is outside the action space {_space(num_actions)}: not an integer")
        value = int(number)
    else:
        raise ValueError(f"action {action!r} is outside the action space {_space(num_actions)}: a "
                         f"{type(action).__name__}")
    if not 0 <= value < num_actions:
        raise ValueError(f"action {value} is outside the action space {_space(num_actions)}")
    return value


def check_discrete_actions(actions, num_envs: int, num_actions: int) -> np.ndarray:
    """A batch of ``num_envs`` actions as an int64 array of shape ``(num_envs,)``; ``ValueError`` otherwise.

    A scalar is refused even for one env: a batch has one action per env, on every step alike."""
    try:
        batch = np.asarray(actions)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"actions {actions!r} are not an array of {num_envs} integers ({exc})") from None
    if batch.shape != (num_envs,):
        raise ValueError(f"expected a batch of {num_envs} actions with shape ({num_envs},), got shape {batch.shape}")
    kind = batch.dtype.kind
    if kind not in "iuf":
        raise ValueError(f"actions must be integers, got dtype {batch.dtype}")
    if kind == "f":
        # Compare in the array's own dtype before any cast, so nothing wraps or saturates unnoticed.
        bad = ~np.isfinite(batch) | (batch != np.floor(batch))
        if bad.any():
            raise ValueError(f"action {batch[bad][0].item()!r} is outside the action space {_space(num_actions)}: "
                             "not an integer")
    out_of_range = (batch < 0) | (batch >= num_actions)
    if out_of_range.any():
        bad_value = batch[out_of_range][0]
        raise ValueError(f"action {bad_value.item()!r} is outside the action space {_space(num_actions)}")
    return batch.astype(np.int64, copy=False)


def check_waypoint_action(action) -> np.ndarray:
    """A quadrotor ``waypoint`` action as a float64 (3,) array in ``Box(-1, 1, (3,))`` (a hair of rounding
    beyond 1 is clipped); ``ValueError`` otherwise."""
    try:
        values = np.asarray(action, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"waypoint action {action!r} is not an array of 3 numbers") from None
    if values.shape != (3,):
        raise ValueError(f"waypoint actions have shape (3,), got {np.shape(action)}")
    if not np.isfinite(values).all():
        raise ValueError(f"waypoint action {values.tolist()} contains NaN or inf")
    if np.abs(values).max() > 1.0 + 1e-6:
        raise ValueError(f"waypoint action {values.tolist()} is outside the action space Box(-1, 1, (3,))")
    return np.clip(values, -1.0, 1.0)


def check_route_action(action, points: int) -> np.ndarray:
    """A quadrotor ``route`` action as a float64 ``(points, 4)`` array of leg ends ``(x, y, z, pass radius)``
    (world metres, radius >= 0); ``ValueError`` otherwise."""
    try:
        values = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"route action {action!r} is not an array of numbers") from None
    if values.size != points * 4:
        raise ValueError(f"route actions have shape ({points}, 4), got {np.shape(action)}")
    values = values.reshape(points, 4)
    if not np.isfinite(values).all():
        raise ValueError(f"route action contains NaN or inf: {values.tolist()}")
    if (values[:, 3] < 0).any():
        raise ValueError(f"route pass radii must be >= 0, got {values[:, 3].tolist()}")
    return values
