"""Gymnasium interfaces over :class:`~hrgl_bench.envs.grid.core.GridCore`.

``GridCoverageEnv`` is one environment; ``GridCoverageVectorEnv`` is N in lockstep with next-step
autoreset. Both produce the observation documented in :mod:`hrgl_bench.envs.observation` and the
per-episode metrics of :meth:`GridCore.metrics` in ``info``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from hrgl_bench.envs.actions import check_discrete_action
from hrgl_bench.envs.config import TaskConfig, grid_task_for_map
from hrgl_bench.envs.episodes import SeedArg
from hrgl_bench.envs.grid.core import AutoresetStep, GridCore
from hrgl_bench.envs.grid.render import render_map_rgb
from hrgl_bench.envs.task import check_render_mode, make_task_config
from hrgl_bench.maps.gridmap import GridMap


class GridCoverageEnv(gym.Env):
    """UAV coverage path planning on a grid map (paper section 2.2).

    The UAV starts on a random landing cell with a random battery budget and must cover as many target
    cells as its camera can see, then land on a landing zone before the battery runs out.

    * Actions: ``Discrete(6)`` north, east, south, west, hover, land (``Discrete(5)`` without hover).
    * Observation: ``Dict(local, global, battery, position)``; see :mod:`hrgl_bench.envs.observation`.
    * Reward: uavSim's constants (see :class:`~hrgl_bench.envs.config.RewardConfig`).
    * Termination: landing, or an empty battery (a crash unless landed). Truncation: ``max_steps``.
    * ``info``: the episode metrics of :meth:`~hrgl_bench.envs.task.CoverageTask.read_metrics` (coverage,
      landed, crashed, cral, steps, battery, ..., ``steps_to_<milestone>``, -1 until reached) and
      ``action_mask``, the (A,) bool actions allowed next under ``TaskConfig.action_mask`` (also
      :meth:`action_masks`, the method sb3-contrib's MaskablePPO reads).

    Keyword arguments are :class:`~hrgl_bench.envs.config.TaskConfig` fields, e.g. ``map="mahan"``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}

    def __init__(self, config: TaskConfig | None = None, render_mode: str | None = None,
                 gmap: GridMap | None = None, **overrides: Any):
        self.config = make_task_config(config, overrides, preset=grid_task_for_map)
        check_render_mode(render_mode, self.metadata)
        self.render_mode = render_mode
        self.core = GridCore(self.config, 1, gmap=gmap)
        self.map = self.core.map
        self.observation_space = self.core.observation_shape.space()
        self.action_space = gym.spaces.Discrete(self.core.num_actions)
        self._trajectory: list[tuple[int, int]] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed(seed)
        self.core.reset(observe=False)
        self._trajectory = [self.core.cell_of(0)]
        return self.core.observe_one(0), self._info()

    def step(self, action):
        if self.core.done[0]:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        reward, terminated, truncated = self.core.step_one(self._checked_action(action))
        if self.render_mode is not None:
            self._trajectory.append(self.core.cell_of(0))
        return self.core.observe_one(0), reward, terminated, truncated, self._info()

    def _checked_action(self, action) -> int:
        return check_discrete_action(action, self.core.num_actions)

    def _info(self) -> dict[str, Any]:
        info = self.core.metrics_of(0)
        info["action_mask"] = self.action_masks()
        return info

    def action_masks(self) -> np.ndarray:
        """(A,) bool: the actions allowed in the current state (see :mod:`hrgl_bench.envs.masks`)."""
        core = self.core
        return core.masker.mask_one(int(core.pos[0]), core.budget_one(0))

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return render_map_rgb(self.map, uncovered=self.core.coverage.uncovered_map(0),
                              targets=self.core.coverage.target_map(0),
                              position=self.core.cell_of(0), trajectory=self._trajectory,
                              footprint_half_size=self.config.sensor_half_size)


AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def check_autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    """An :class:`~gymnasium.vector.AutoresetMode` or its value (``"NextStep"``, ``"SameStep"``)."""
    if isinstance(mode, AutoresetMode) and mode in AUTORESET_MODES:
        return mode
    for known in AUTORESET_MODES:
        if isinstance(mode, str) and mode == known.value:
            return known
    raise ValueError(f"autoreset_mode must be one of {', '.join(m.value for m in AUTORESET_MODES)} (or the "
                     f"AutoresetMode), got {mode!r}")


def _start_pairs(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Each env's start as the single env's ``info["start_cell"]``, a (row, col) tuple, in an object array: how
    gymnasium's ``SyncVectorEnv`` batches a tuple-valued info."""
    pairs = np.empty(len(rows), dtype=object)
    pairs[:] = list(zip(rows.tolist(), cols.tolist(), strict=True))
    return pairs


class GridCoverageVectorEnv(VectorEnv):
    """N grid coverage environments in one batched numpy core, with autoreset in either of gymnasium's modes.

    ``autoreset_mode=AutoresetMode.NEXT_STEP`` (the default): on the step after an env terminates or
    truncates, that env is reset instead of stepped: its action is ignored (but still checked), its reward is 0
    and its observation is the new episode's first.

    ``autoreset_mode=AutoresetMode.SAME_STEP``: an env that terminates or truncates is reset in the same step,
    as gymnasium 1.x defines the mode: the step returns the new episode's first observation with the finished
    step's reward and flags, ``info["final_obs"]`` (an object array holding the finished envs' last
    observations, None elsewhere) and ``info["final_info"]`` (their last step's info, batched), each with its
    ``_final_obs`` / ``_final_info`` mask; the rest of ``info`` describes the new episodes.

    ``copy=True`` (the default, as gymnasium's own vector envs) returns fresh observation arrays on every call,
    so code that keeps ``obs`` across steps (replay buffers, CleanRL's ``obs = next_obs``) sees what it stored.
    ``copy=False`` is the fast path: the arrays are the core's buffers, overwritten by the next ``step`` or
    ``reset``; copy what you keep. With ``gym.make_vec`` pass both as keywords: ``gym.make_vec(id, num_envs=N,
    copy=False, autoreset_mode="SameStep")``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, config: TaskConfig | None = None, copy: bool = True,
                 render_mode: str | None = None, gmap: GridMap | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, **overrides: Any):
        self.config = make_task_config(config, overrides, preset=grid_task_for_map)
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if not isinstance(copy, bool | np.bool_):
            raise ValueError(f"copy must be True or False, got {copy!r}")
        self.autoreset_mode = check_autoreset_mode(autoreset_mode)
        # An instance's own metadata, so wrappers and gymnasium's checks read the mode this env runs in.
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.num_envs = int(num_envs)
        self.core = GridCore(self.config, self.num_envs, gmap=gmap)
        self.copy = bool(copy)
        self.render_mode = render_mode
        self.single_observation_space = self.core.observation_shape.space()
        self.single_action_space = gym.spaces.Discrete(self.core.num_actions)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._zeros = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: SeedArg = None, options: dict | None = None):
        """``seed``: an int (env i gets ``seed + i``), a list of one int or None per env (None keeps that env's
        generator, as in gymnasium's ``SyncVectorEnv``), or None."""
        if seed is not None:
            self.core.seed(seed)
            if not isinstance(seed, list | tuple | np.ndarray):
                self.action_space.seed(seed)
        self.core.reset(observe=False)
        self._needs_reset[:] = False
        return self._out(self.core.observe()), self._info()

    def step(self, actions):
        # Checked before the autoreset branch, so a bad batch is refused on every step alike.
        actions = self.core.check_actions(actions)
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            return self._step_same_step(actions)
        resetting = self._needs_reset
        if resetting.any():
            self.core.reset(np.flatnonzero(resetting), observe=False)
            safe = np.where(resetting, 0, actions)
            result = self.core.step(safe, active=~resetting, checked=True)
        else:
            result = self.core.step(actions, checked=True)
        self._needs_reset = result.terminated | result.truncated
        obs = self.core.observe()
        return self._out(obs), result.reward, result.terminated, result.truncated, self._info()

    def _step_same_step(self, actions: np.ndarray):
        step = self.core.step_autoreset(actions, checked=True, final_info=True)
        info = self._info()
        if len(step.finished):
            info.update(self._final_info(step))
        result = step.result
        return self._out(step.obs), result.reward, result.terminated, result.truncated, info

    def _final_info(self, step: AutoresetStep) -> dict[str, Any]:
        """``final_obs`` and ``final_info`` laid out as gymnasium's ``SyncVectorEnv`` lays them out: an object
        array of single-env observations, and each info key batched with zeros where no episode ended."""
        finished = np.zeros(self.num_envs, dtype=bool)
        finished[step.finished] = True
        final_obs = np.full(self.num_envs, None, dtype=object)
        for j, env in enumerate(step.finished.tolist()):
            final_obs[env] = {key: value[j] for key, value in step.final_obs.items()}
        final_info: dict[str, Any] = {}
        for key, values in {**step.final_metrics, "action_mask": step.final_masks}.items():
            column = np.zeros((self.num_envs, *values.shape[1:]), dtype=values.dtype)
            column[step.finished] = values
            final_info[key] = column
            final_info[f"_{key}"] = finished.copy()
        pairs = np.full(self.num_envs, None, dtype=object)
        pairs[step.finished] = _start_pairs(step.final_metrics["start_row"], step.final_metrics["start_col"])
        final_info["start_cell"], final_info["_start_cell"] = pairs, finished.copy()
        return {"final_obs": final_obs, "_final_obs": finished, "final_info": final_info,
                "_final_info": finished.copy()}

    def _out(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        # Copying the built buffers is about twice as fast as building into fresh arrays (measured at N = 1024:
        # gathers into new memory are slower than one memcpy of it).
        return {k: v.copy() for k, v in obs.items()} if self.copy else obs

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = {}
        mask = np.ones(self.num_envs, dtype=bool)
        for key, value in self.core.metrics().items():
            info[key] = value
            info[f"_{key}"] = mask
        info["start_cell"], info["_start_cell"] = _start_pairs(info["start_row"], info["start_col"]), mask
        info["action_mask"] = self.action_masks()
        info["_action_mask"] = mask
        return info

    def action_masks(self) -> np.ndarray:
        """(N, A) bool: the actions allowed in each env's current state (an env about to autoreset shows its
        finished state's mask; its next action is ignored)."""
        return self.core.action_masks()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return tuple(render_map_rgb(self.core.map, uncovered=self.core.coverage.uncovered_map(i),
                                    targets=self.core.coverage.target_map(i), position=self.core.cell_of(i),
                                    footprint_half_size=self.config.sensor_half_size)
                     for i in range(self.num_envs))
