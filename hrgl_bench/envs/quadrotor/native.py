"""Calling MuJoCo's C ``mj_step`` from numba-compiled code.

The flight loop (:mod:`hrgl_bench.envs.quadrotor.flight`) runs the controller, the physics and the per-tick
checks without returning to Python, because at about 4 us per physics step the Python around each step would
cost as much as the physics itself. It calls ``mj_step`` of the very library the ``mujoco`` package has loaded:
``ctypes`` opens the same shared object (the loader hands back the loaded copy, so there is one MuJoCo in the
process), and the raw ``mjModel*`` / ``mjData*`` come from the bindings' ``_address``.

The function's address is an argument of the compiled code rather than a constant baked into it, so numba can
cache the compiled loop on disk and a new process, whose library may sit at another address, reuses it.
"""

from __future__ import annotations

import ctypes
import glob
import os
from functools import lru_cache

import mujoco
from llvmlite import ir
from numba import types
from numba.extending import intrinsic


class NativeMujocoError(RuntimeError):
    """The MuJoCo shared library could not be found next to the ``mujoco`` package."""


def _library_candidates() -> list[str]:
    package = os.path.dirname(mujoco.__file__)
    patterns = ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll")
    return sorted(path for pattern in patterns for path in glob.glob(os.path.join(package, pattern)))


@lru_cache(maxsize=1)
def mj_step_address() -> int:
    """Address of ``mj_step`` in the MuJoCo library that the ``mujoco`` package uses."""
    candidates = _library_candidates()
    if not candidates:
        raise NativeMujocoError(
            f"no MuJoCo shared library (libmujoco.so*, libmujoco*.dylib, mujoco*.dll) in "
            f"{os.path.dirname(mujoco.__file__)}; the compiled flight loop needs it")
    library = ctypes.CDLL(candidates[0])
    return int(ctypes.cast(library.mj_step, ctypes.c_void_p).value)


def simulation_handles(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int, int]:
    """``(mj_step address, mjModel*, mjData*)`` for :func:`call_mj_step`."""
    return mj_step_address(), int(model._address), int(data._address)


@intrinsic
def call_mj_step(typingctx, function, model, data):
    """``mj_step(model, data)`` through the function pointer ``function`` (all three are integer addresses)."""
    signature = types.void(types.intp, types.intp, types.intp)

    def codegen(context, builder, sig, args):
        pointer = ir.IntType(8).as_pointer()
        step_type = ir.FunctionType(ir.VoidType(), [pointer, pointer])
        step = builder.inttoptr(args[0], step_type.as_pointer())
        builder.call(step, [builder.inttoptr(args[1], pointer), builder.inttoptr(args[2], pointer)])
        return context.get_dummy_value()

    return signature, codegen
