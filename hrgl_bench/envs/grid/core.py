"""The batched grid coverage core: N environments stepped in lockstep with numpy, no per-env loop.

Step semantics (paper 2.2, uavSim where the paper is silent):

1. The action is applied. A move into an obstacle, an NFZ or off the map leaves the UAV in place and
   counts as a safety-controller activation, as does LAND off a landing zone. LAND on a landing zone
   lands and ends the episode. HOVER stays.
2. Every action, LAND included, costs one unit of battery.
3. Unless it just landed, the UAV's camera covers the targets it sees from its new cell. The view at
   reset does not count: nothing is seen before the first action.
4. Reward: ``coverage`` per newly covered cell, ``step`` unless the step ended landed, ``blocked`` per
   safety activation, ``crash`` when the battery is empty and the UAV has not landed.
5. The episode terminates on landing or an empty battery (a crash if not landed), and truncates at
   ``max_steps``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrgl_bench.envs.actions import check_discrete_actions
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.coverage import CoverageTracker
from hrgl_bench.envs.observation import START_TABLE_BYTES, StartViews
from hrgl_bench.envs.task import CoverageTask, StepResult
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.visibility import cached_visibility, footprint_offsets


def sensor_cells(gmap: GridMap, config: TaskConfig, coverage: CoverageTracker) -> np.ndarray:
    """``(H*W, F)`` padded indices each cell's camera sees; unseen offsets point at the padding cell."""
    h, w = gmap.shape
    table = cached_visibility(gmap, config.sensor_half_size, config.line_of_sight)
    offsets = footprint_offsets(config.sensor_half_size)
    rows, cols = gmap.cell_of(np.arange(h * w))
    cells = coverage.layout.to_padded(rows[:, None] + offsets[None, :, 0], cols[:, None] + offsets[None, :, 1])
    return np.where(table, cells, coverage.layout.padding_cell)


@dataclass(slots=True)
class AutoresetStep:
    """One step of :meth:`GridCore.step_autoreset`: the step, and what the envs that finished on it left."""

    result: StepResult
    done: np.ndarray
    """(N,) bool: terminated or truncated on this step."""
    obs: dict[str, np.ndarray]
    """The core's observation buffers (overwritten by the next step): each finished env's row is already the
    first observation of its next episode."""
    finished: np.ndarray
    """int64 indices of the envs whose episode ended on this step."""
    final_obs: dict[str, np.ndarray]
    """The finished envs' last observations, ``(len(finished), ...)`` arrays of their own."""
    final_return: np.ndarray
    """The finished episodes' returns (float64) ..."""
    final_steps: np.ndarray
    """... and lengths (int32), ``(len(finished),)``."""
    final_metrics: dict[str, np.ndarray] | None = None
    """With ``final_info``: the finished episodes' metrics (:meth:`CoverageTask.read_metrics`)."""
    final_masks: np.ndarray | None = None
    """With ``final_info``: the finished envs' action masks in their last state."""


class GridCore(CoverageTask):
    """N coverage environments on one map, stepped in lockstep (the episode state is :class:`CoverageTask`'s)."""

    def __init__(self, config: TaskConfig, num_envs: int, seed: int | np.random.SeedSequence | None = None,
                 gmap: GridMap | None = None):
        super().__init__(config, num_envs, gmap)
        self.sensor = sensor_cells(self.map, config, self.coverage)
        self._reward = config.reward
        # Reward terms fixed by (cell, action): the step cost unless landing, and the safety penalty.
        self._action_reward = (config.reward.step * ~self.moves.lands
                               + config.reward.blocked * self.moves.refused).astype(np.float64)
        self.seed(seed)
        self._start_views: StartViews | bool | None = None  # None: not built yet (see _make_start_views)

    @property
    def observation_shape(self):
        return self.observer.shape

    def reset(self, envs: np.ndarray | None = None, observe: bool = True) -> dict[str, np.ndarray] | None:
        """Start new episodes in ``envs`` (all when None); returns the observation buffers if asked."""
        envs = np.arange(self.num_envs) if envs is None else np.asarray(envs, dtype=np.int64).reshape(-1)
        if len(envs):
            self._begin_episodes(envs)
        return self.observe() if observe else None

    def observe(self) -> dict[str, np.ndarray]:
        return self.observer.build(self._obs, self.pos, self.coverage, self.battery)

    def budget(self) -> np.ndarray:
        """(N,) actions each env may still take: its battery, or the steps left before ``max_steps``."""
        return np.minimum(self.battery, self.max_steps - self.steps)

    def budget_one(self, env: int = 0) -> int:
        """:meth:`budget` of one env, as a Python int (the single env's per-step path, without an (N,) array)."""
        return min(int(self.battery[env]), self.max_steps - int(self.steps[env]))

    def action_masks(self) -> np.ndarray:
        """(N, A) bool: the actions allowed now under the task's ``action_mask`` rule (:mod:`.masks`)."""
        return self.masker(self.pos, self.budget())

    def check_actions(self, actions) -> np.ndarray:
        """The batch as int64 of shape (num_envs,), checked by value (:mod:`hrgl_bench.envs.actions`)."""
        return check_discrete_actions(actions, self.num_envs, self.num_actions)

    def step(self, actions, active: np.ndarray | None = None, *, checked: bool = False) -> StepResult:
        """Advance every env (or only ``active`` ones) by one action.

        ``checked=True`` skips action validation for callers that have already validated them.
        """
        if not checked:
            actions = self.check_actions(actions)
        live = ~self.done if active is None else np.asarray(active, dtype=bool)
        stale = self.done if active is None else self.done & live
        if stale.any():
            raise RuntimeError(f"env(s) {np.flatnonzero(stale).tolist()} stepped after their episode "
                               "ended; call reset first")
        all_live = active is None
        pos = self.pos
        key = pos * self.num_actions + actions
        moves = self.moves
        next_cell = moves.next_cell.take(key)
        refused = moves.refused.take(key)
        lands = moves.lands.take(key)
        reward = self._action_reward.take(key)
        if not all_live:
            next_cell = np.where(live, next_cell, pos)
            refused &= live
            lands &= live
            reward *= live
        self.pos = next_cell
        spent = np.int32(1) if all_live else live.astype(np.int32)
        self.battery -= spent
        self.steps += spent
        self.landed |= lands
        self.safety_activations += refused
        cells = self.sensor[next_cell]
        sensing = ~lands if all_live else live & ~lands
        if not sensing.all():
            cells = np.where(sensing[:, None], cells, self.coverage.layout.padding_cell)
        newly = self.coverage.apply_view(cells, self.steps)
        empty = self.battery <= 0
        if not all_live:
            empty &= live
        terminated = lands | empty
        if empty.any():
            crashed = empty & ~self.landed
            self.crashed |= crashed
            reward += self._reward.crash * crashed
        if newly.any():
            reward += self._reward.coverage * newly
        truncated = self.steps >= self.max_steps
        if truncated.any():
            truncated &= ~terminated
            if not all_live:
                truncated &= live
        self.return_reward += reward
        self.done |= terminated | truncated
        return StepResult(reward, terminated, truncated, newly, refused)

    def step_autoreset(self, actions, *, checked: bool = False, final_info: bool = False,
                       out: dict[str, np.ndarray] | None = None) -> AutoresetStep:
        """Step every env and restart, in the same call, those whose episode ended (same-step autoreset, what
        SB3's ``VecEnv`` and gymnasium's ``AutoresetMode.SAME_STEP`` do): the observation holds the new
        episodes' first views, the finished episodes' last views, returns and lengths are returned beside it
        (with ``final_info`` their metrics and last masks too: a dozen gathers more per step). Every env must be
        running (the previous call left none finished). The observation is built into ``out`` (buffers of
        :meth:`ObservationBuilder.allocate`), by default the core's own."""
        result = self.step(actions, checked=checked)
        obs = self.observe() if out is None else self.observer.build(out, self.pos, self.coverage, self.battery)
        done = result.terminated | result.truncated
        finished = np.flatnonzero(done)
        if not len(finished):
            return AutoresetStep(result, done, obs, finished, {}, self.return_reward[finished],
                                 self.steps[finished])
        # take() copies (the finished rows outlive the rewrite below), at a third of fancy indexing's cost.
        final = AutoresetStep(result, done, obs, finished,
                              {key: value.take(finished, axis=0) for key, value in obs.items()},
                              self.return_reward.take(finished), self.steps.take(finished))
        if final_info:
            final.final_metrics = self.read_metrics(lambda column: column.take(finished, axis=0))
            final.final_masks = self.masker(self.pos[finished], self.budget()[finished])
        self.reset(finished, observe=False)
        if self._start_views is None:
            self._start_views = self._make_start_views()
        if self._start_views:
            self._start_views.write(obs, finished, self.pos, self.battery)
        else:
            self.observer.build_rows(obs, finished, self.pos, self.coverage, self.battery)
        return final

    def _make_start_views(self) -> StartViews | bool:
        """The first-observation table of :class:`StartViews`, built at the first autoreset; False where targets
        change per episode or the table would be too big (then restarted rows are rebuilt)."""
        cells = self.starts.landing_cells
        fits = StartViews.table_bytes(self.observer, len(cells)) <= START_TABLE_BYTES
        if self.config.random_targets or not fits:
            return False
        return StartViews(self.observer, self.coverage, cells, self.map.target)

    def step_one(self, action: int, env: int = 0) -> tuple[float, bool, bool]:
        """Step one env with Python scalars: the same rules and tables as :meth:`step`, minus the
        per-call array overhead that dominates at N = 1. Returns (reward, terminated, truncated)."""
        if self.done[env]:
            raise RuntimeError(f"env {env} stepped after its episode ended; call reset first")
        key = int(self.pos[env]) * self.num_actions + action
        moves = self.moves
        cell = int(moves.next_cell.flat[key])
        lands = bool(moves.lands.flat[key])
        refused = bool(moves.refused.flat[key])
        reward = float(self._action_reward.flat[key])
        self.pos[env] = cell
        self.battery[env] -= 1
        self.steps[env] += 1
        steps = int(self.steps[env])
        if refused:
            self.safety_activations[env] += 1
        if lands:
            self.landed[env] = True
        else:
            reward += self._reward.coverage * self.coverage.apply_view_one(env, self.sensor[cell], steps)
        terminated = lands or int(self.battery[env]) <= 0
        if terminated and not lands and not self.landed[env]:
            self.crashed[env] = True
            reward += self._reward.crash
        truncated = not terminated and steps >= self.max_steps
        self.return_reward[env] += reward
        if terminated or truncated:
            self.done[env] = True
        return reward, terminated, truncated
