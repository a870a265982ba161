"""Stable-Baselines3 on the batched grid core: :class:`GridCoverageSB3VecEnv`, an SB3 ``VecEnv`` that steps its N
envs in one :class:`~hrgl_bench.envs.grid.core.GridCore` call (needs the ``sb3`` extra).

SB3's algorithms take a ``VecEnv`` as they find it, so no other wrapper is needed::

    from sb3_contrib import MaskablePPO
    from hrgl_bench.integrations.sb3 import GridCoverageSB3VecEnv
    from hrgl_bench.runner.suites import suite_task

    env = GridCoverageSB3VecEnv(64, suite_task("urban"), seed=0)   # exactly the suite's task
    MaskablePPO("MultiInputPolicy", env, n_steps=64, batch_size=1024, seed=0).learn(40_960)

The ``VecEnv`` contract, as SB3's own ``DummyVecEnv`` keeps it:

* ``step`` resets a finished env in the same call: the observation is its new episode's first, and its
  ``info`` holds ``"terminal_observation"`` (the finished episode's last observation) and ``"TimeLimit.truncated"``
  (truncated, not terminated; SB3 bootstraps those).
* Observations are arrays no one else holds on every call (SB3 keeps the last one across a step): sets of
  buffers are reused only once nothing outside the adapter holds them (:class:`ObservationSets`); rewards
  float32.
* ``seed(s)`` seeds env i with ``s + i`` at the next ``reset``, the single env's rule, so env i of this adapter
  replays a ``GridCoverageEnv`` seeded ``s + i``.

A finished env's ``info`` also holds ``"episode"`` (``{"r", "l", "t"}`` as SB3's ``Monitor`` writes it, so SB3 logs
``ep_rew_mean`` and ``ep_len_mean`` with no wrapper), and with ``episode_metrics=True`` the episode's metrics
(``coverage``, ``landed``, ``cral``, ... of :meth:`~hrgl_bench.envs.task.CoverageTask.read_metrics`; off by default:
a dozen gathers more on every step that ends an episode). The running envs' ``info`` is one
empty dict, shared among them (a new one each step; SB3 and its wrappers write only to finished envs' infos): copy
it before writing to it.

Action masks: :meth:`~GridCoverageSB3VecEnv.action_masks` is the (N, A) batch, and ``env_method("action_masks")``
its rows, the path sb3-contrib's ``MaskablePPO`` takes. Which actions they allow is the task's ``action_mask``
rule: every suite uses ``"return"`` (no action after which the UAV cannot get home), while ``TaskConfig``'s
default is ``"refused"``; :func:`hrgl_bench.runner.suites.suite_task` gives a suite's own task (this module sits
below the runner and does not read suites itself).
"""

from __future__ import annotations

import sys
import time
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from hrgl_bench.extras import missing_extra

try:
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn
except ImportError as exc:  # the optional extra
    raise missing_extra("sb3", "stable_baselines3", "hrgl_bench.integrations.sb3") from exc

from hrgl_bench.envs.config import TaskConfig, grid_task_for_map
from hrgl_bench.envs.grid.core import AutoresetStep, GridCore
from hrgl_bench.envs.grid.render import render_map_rgb
from hrgl_bench.envs.observation import OBS_KEYS, ObservationBuilder
from hrgl_bench.envs.task import check_render_mode, make_task_config
from hrgl_bench.maps.gridmap import GridMap

MASK_METHOD = "action_masks"
"""The one per-env method: sb3-contrib's name for the mask (``sb3_contrib.common.maskable.utils``)."""


# Without the GIL (a free-threaded build) reference counts may be deferred, so no set is reused there.
REFCOUNTS_EXACT = getattr(sys, "_is_gil_enabled", lambda: True)()


class ObservationSets:
    """The observation buffers the adapter hands out, each set reused once nothing but this pool holds any of its
    arrays (their reference counts say so, as numpy's own elision of temporaries reads them).

    SB3 keeps each observation for a step or two and copies what it stores, so a few sets serve a whole run and
    no step pays for a copy of the batch (at N = 1024 the copy cost a tenth to a fifth of the step). Whoever
    still holds an array keeps its set out of reuse; when every kept set is held, a fresh one is made and not
    kept, so a caller that stores every observation costs what a copy would, and the pool stays :data:`KEEP`
    sets small."""

    KEEP = 4

    def __init__(self, builder: ObservationBuilder, num_envs: int):
        self._builder, self._num_envs = builder, num_envs
        self._sets: list[dict[str, np.ndarray]] = []
        # The count of an array that only its set's dict holds, read as take() reads it (the generator's
        # variable and getrefcount's argument are two of the references).
        probe = builder.allocate(1)
        self._free = max(sys.getrefcount(value) for value in probe.values())

    def take(self) -> dict[str, np.ndarray]:
        """A set of buffers no one else holds (its static channels rewritten: a holder may have written to them)."""
        if not REFCOUNTS_EXACT:
            return self._builder.allocate(self._num_envs)
        free = self._free
        for buffers in self._sets:
            if all(sys.getrefcount(value) <= free for value in buffers.values()):
                self._builder.refill_static(buffers)
                return buffers
        fresh = self._builder.allocate(self._num_envs)
        if len(self._sets) < self.KEEP:
            self._sets.append(fresh)
        return fresh


class GridCoverageSB3VecEnv(VecEnv):
    """N grid coverage envs as one Stable-Baselines3 ``VecEnv`` (see the module's docstring for the contract).

    ``config`` is the task (default: the registered task of ``map``, as ``GridCoverageEnv``); keyword arguments
    override its :class:`~hrgl_bench.envs.config.TaskConfig` fields. ``seed`` seeds the envs now (SB3's
    ``seed()``, which algorithms call with their own seed, reseeds them at the next ``reset``).
    ``episode_metrics=True`` adds each finished episode's metrics to its ``info``."""

    def __init__(self, num_envs: int, config: TaskConfig | None = None, *, seed: int | Sequence[int] | None = None,
                 episode_metrics: bool = False, render_mode: str | None = None, gmap: GridMap | None = None,
                 **overrides: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        check_render_mode(render_mode, {"render_modes": ["rgb_array"]})
        if not isinstance(episode_metrics, bool | np.bool_):
            raise ValueError(f"episode_metrics must be True or False, got {episode_metrics!r}")
        self.episode_metrics = bool(episode_metrics)
        self.config = make_task_config(config, overrides, preset=grid_task_for_map)
        self.core = GridCore(self.config, int(num_envs), seed=seed, gmap=gmap)
        self.render_mode = render_mode  # read through get_attr by VecEnv.__init__
        super().__init__(int(num_envs), self.core.observation_shape.space(),
                         gym.spaces.Discrete(self.core.num_actions))
        self._actions: np.ndarray | None = None
        self._started = time.perf_counter()  # the origin of "episode"["t"], as Monitor's
        self._buffers = ObservationSets(self.core.observer, self.num_envs)

    # --- the VecEnv interface -----------------------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        options = [o for o in self._options if o]
        if options:
            raise ValueError(f"the grid envs take no reset options, got {options[0]!r}")
        if any(s is not None for s in self._seeds):
            self.core.seed(self._seeds)
        self._reset_seeds()
        self._reset_options()
        self.core.reset(observe=False)
        self._actions = None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        core = self.core
        return _handed_out(core.observer.build(self._buffers.take(), core.pos, core.coverage, core.battery))

    def step_async(self, actions: np.ndarray) -> None:
        # Checked here, so a bad batch fails at the call that passed it (one line naming the value).
        self._actions = self.core.check_actions(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async(actions) first")
        step = self.core.step_autoreset(self._actions, checked=True, final_info=self.episode_metrics,
                                        out=self._buffers.take())
        self._actions = None
        # The running envs share one empty dict (a new one each step): N fresh dicts a step cost, with the garbage
        # collections they trigger, a fifth of the step at N = 1024, and SB3 writes only to finished envs' infos.
        infos: list[dict[str, Any]] = [{}] * self.num_envs
        if len(step.finished):
            self._final_infos(step, infos)
        return _handed_out(step.obs), step.result.reward.astype(np.float32), step.done, infos

    def _final_infos(self, step: AutoresetStep, infos: list[dict[str, Any]]) -> None:
        """Fill the finished envs' infos: one loop over the few envs that ended, never over all N, over columns
        turned into Python lists at once (``tolist`` runs in C; reading numpy scalars one by one would not) and
        the last observations' rows taken as views by iterating the arrays (in C, not one index at a time). One
        flat zip, no nested ones: this runs on most random-action steps, where each Python operation counts."""
        local_key, global_key, battery_key, position_key = OBS_KEYS  # named once: a dict display is fastest
        final = step.final_obs
        finished = step.finished
        elapsed = round(time.perf_counter() - self._started, 6)
        for env, local, glob, battery, position, truncated, ret, length in zip(
                finished.tolist(), final[local_key], final[global_key], final[battery_key], final[position_key],
                step.result.truncated.take(finished).tolist(),  # the core's truncation excludes termination
                step.final_return.tolist(), step.final_steps.tolist(), strict=True):
            infos[env] = {"terminal_observation": {local_key: local, global_key: glob, battery_key: battery,
                                                   position_key: position},
                          "TimeLimit.truncated": truncated,
                          "episode": {"r": round(ret, 6), "l": length, "t": elapsed}}  # Monitor's
        if step.final_metrics is not None:
            keys = list(step.final_metrics)
            rows = zip(*(column.tolist() for column in step.final_metrics.values()), strict=True)
            for env, row in zip(finished.tolist(), rows, strict=True):
                infos[env].update(zip(keys, row, strict=True))

    def close(self) -> None:
        """Nothing to release: the core is numpy arrays."""

    def action_masks(self) -> np.ndarray:
        """(N, A) bool: the actions each env allows now, under the task's ``action_mask`` rule."""
        return self.core.action_masks()

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Only ``"action_masks"``: each env's (A,) mask, the rows of :meth:`action_masks` (one batched call)."""
        if method_name != MASK_METHOD:
            raise AttributeError(f"the grid envs have no per-env method {method_name!r} (this adapter's: "
                                 f"{MASK_METHOD})")
        if method_args or method_kwargs:
            raise TypeError(f"{MASK_METHOD}() takes no arguments, got {method_args!r} {method_kwargs!r}")
        return list(self.action_masks()[self._index_array(indices)])

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The adapter's attribute, once per env: all N envs share one task, so they share its attributes."""
        value = getattr(self, attr_name)
        return [value] * len(self._index_array(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of all envs at once (they share one core: one env's cannot differ)."""
        if len(self._index_array(indices)) != self.num_envs:
            raise ValueError(f"the grid envs share one task, so {attr_name!r} is set for all of them or none "
                             f"(indices=None), got indices {indices!r}")
        setattr(self, attr_name, value)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """No env is wrapped: there are no per-env gymnasium envs to wrap."""
        return [False] * len(self._index_array(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(f"the render mode is {self.render_mode!r}; images need render_mode='rgb_array'",
                          stacklevel=2)
            return [None] * self.num_envs
        core = self.core
        return [render_map_rgb(core.map, uncovered=core.coverage.uncovered_map(i),
                               targets=core.coverage.target_map(i), position=core.cell_of(i),
                               footprint_half_size=self.config.sensor_half_size) for i in range(self.num_envs)]

    def _index_array(self, indices: VecEnvIndices) -> np.ndarray:
        """``indices`` (None, an int or several) as int64 env indices, each checked to be one of the envs."""
        chosen = np.arange(self.num_envs) if indices is None else np.asarray(list(self._get_indices(indices)))
        if chosen.dtype.kind not in "iu" and len(chosen):
            raise ValueError(f"env indices must be integers, got {indices!r}")
        if len(chosen) and (chosen.min() < 0 or chosen.max() >= self.num_envs):
            raise ValueError(f"env indices must lie in [0, {self.num_envs}), got {indices!r}")
        return chosen.astype(np.int64)


def _handed_out(buffers: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A dict of its own over the arrays: whoever holds it holds the arrays, so :class:`ObservationSets` sees it."""
    return dict(buffers)
