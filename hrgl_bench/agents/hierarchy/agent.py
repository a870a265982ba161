"""The hierarchical agent family: the HRL baseline, ACHMP and HRGL (paper sections 2.1, 3 and 4).

* **High level**: a Double DQN on ``global``, ``battery`` and ``position``. Its actions are the subgoals
  of :class:`~hrgl_bench.agents.hierarchy.subgoals.SubgoalSpace` plus "return and land". It decides again after
  ``subgoal_horizon`` (k) low-level steps, or earlier when the subgoal is reached, and learns from SMDP
  transitions: the discounted sum of extrinsic rewards over the option, bootstrapped with gamma**steps.
  "Return and land" is a commitment: it lasts until the episode ends, never cut at k.
* **Low level**: a goal-conditioned Double DQN on ``local``, ``battery`` and ``goal`` (the subgoal's
  offset over the map size, and a return flag) over the moves and hover. Its intrinsic reward is
  ``-||position - subgoal|| / max(H, W)`` plus ``arrival_bonus`` on arrival. Under "return and land",
  once it stands on its landing subgoal the hierarchy issues LAND.
* **ACHMP** adds the adjacency network psi and, on the high level's Boltzmann policy
  ``pi(g|s) = softmax(Q(s, .) / T)``, the loss ``L_adj = E_s sum_g pi(g|s) max(0, ||psi(s) - psi(g)|| - eps)``.
  A DDQN has no actor to penalise, so this is our formulation of the paper's adjacency constraint; the
  ``hard`` mode masks non-adjacent subgoals instead (an ablation).
* **HRGL** adds coverage landmarks (farthest point sampling over visited cells), target landmarks (one RND
  novelty queue for the run of visited target cells, each episode planning over those still uncovered in it), the
  dynamic goal (the largest uncovered component
  of the pooled target map), a Dijkstra plan over psi-distances whose first landmark gives a pseudo-
  landmark, and ``L_lm`` of the same hinge form toward it. The pseudo-landmark is computed when the high
  level decides and stored beside its transition, so each update reuses it rather than replanning.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch

from hrgl_bench.agents.base import GridState
from hrgl_bench.agents.dqn.learner import DoubleDQN
from hrgl_bench.agents.dqn.networks import ObsSpec, subset
from hrgl_bench.agents.hierarchy import adjacency as adj
from hrgl_bench.agents.hierarchy import landmarks as lm
from hrgl_bench.agents.hierarchy.config import HierarchyConfig
from hrgl_bench.agents.hierarchy.diagnostics import DIAG_PREFIX, LOSS_KEYS, LossWindow
from hrgl_bench.agents.hierarchy.guidance import Guidance
from hrgl_bench.agents.hierarchy.options import (
    InnerSteps,
    OptionHistory,
    OptionState,
    OptionStore,
    live_envs,
    remaining_budget,
)
from hrgl_bench.agents.hierarchy.subgoals import SubgoalSpace, build_subgoal_space
from hrgl_bench.envs.config import Action, TaskConfig
from hrgl_bench.envs.grid.core import GridCore, StepResult, sensor_cells
from hrgl_bench.envs.masks import ActionMasker
from hrgl_bench.maps.graph import UNREACHABLE, bfs_distances, map_graph
from hrgl_bench.maps.gridmap import GridMap, cell_of
from hrgl_bench.seeding import derived_seed, stream

HIGH_KEYS = ("global", "battery", "position")
LOW_KEYS = ("local", "battery", "goal")
GOAL_FEATURES = 7



class HierarchicalAgent(Guidance):
    """HRL / ACHMP / HRGL over any env that yields the shared observation and exposes :class:`GridState`."""

    learns = True

    def __init__(self, gmap: GridMap, obs_spec: ObsSpec, actions: tuple[Action, ...], pool: int,
                 config: HierarchyConfig | None = None, device: torch.device | str = "cpu"):
        self.config = config = config or HierarchyConfig()
        self.name = config.method
        self.map = gmap
        h, w = gmap.shape
        self.shape = (h, w)
        self.subgoals: SubgoalSpace = build_subgoal_space(gmap, pool)
        self.actions = actions
        self.land_index = actions.index(Action.LAND)
        self.low_actions = np.array([i for i, a in enumerate(actions) if a != Action.LAND], dtype=np.int64)
        self.high_spec = ObsSpec(tuple(k for k in obs_spec.keys if k.name in HIGH_KEYS))
        low_base = ObsSpec(tuple(k for k in obs_spec.keys if k.name in ("local", "battery")))
        self.low_spec = low_base.with_key("goal", (GOAL_FEATURES,), "float32")
        self._near = np.float32(1.0 / max(1, self.low_spec["local"].shape[-1] // 2))
        # Every component draws from its own stream of the seed (hrgl_bench.seeding): seed s's low level
        # shares nothing with seed s + 1's high level, as it did with seed + 1 offsets.
        self.high = DoubleDQN(self.high_spec, self.subgoals.num_actions,
                              dataclasses.replace(config.high, seed=derived_seed(config.seed, "high")), device)
        self.low = DoubleDQN(self.low_spec, len(self.low_actions),
                             dataclasses.replace(config.low, seed=derived_seed(config.seed, "low")), device)
        self._scale = np.float32(1.0 / max(h, w))
        self._norm = np.array([max(h - 1, 1), max(w - 1, 1)], dtype=np.float32)
        self._subgoal_rc = np.stack(gmap.cell_of(self.subgoals.cells), axis=1).astype(np.float32)
        self._options = OptionStore(self._new_option_state)
        # The return rule's tables: the home-distance field and, per subgoal, its distance field, so a
        # decision can check that a subgoal's round trip fits the battery.
        self.masker = ActionMasker.for_map(gmap, actions, "return")
        self._subgoal_dist = np.stack([bfs_distances(map_graph(gmap), c) for c in self.subgoals.cells])
        self._subgoal_reserve = self.masker.reserve(self.subgoals.cells)
        # Under the return rule the losses' pi ranges over the subgoals that fit the battery; the battery
        # observation is the battery over the largest budget, set when a task is first seen.
        self._loss_battery_scale: float | None = None
        self._prefill_rng = np.random.default_rng(stream(config.seed, "prefill"))
        self._pseudo_side = np.full((config.high.buffer_size, 2), np.nan, dtype=np.float32)
        adjacency = dataclasses.replace(config.adjacency, seed=derived_seed(config.seed, "adjacency"))
        self.adjacency = adj.AdjacencyTrainer(self.shape, adjacency) if config.uses_adjacency else None
        self.rnd = (lm.RandomNetworkDistillation(self.shape, lm.RNDConfig(lr=config.landmarks.rnd_lr,
                                                                          seed=derived_seed(config.seed, "rnd")))
                    if config.uses_landmarks else None)
        self._coverage_landmarks = np.empty(0, dtype=np.int64)
        self._rnd_cells: list[np.ndarray] = []  # visited cells awaiting the next RND update
        # One target-landmark queue for the whole run, as HIGL keeps it: training offers to it, every env and
        # every core (evaluation included) plans over its entries still uncovered in that env's episode.
        self._target_queue = lm.TargetLandmarkQueue(config.landmarks.queue_size) if config.uses_landmarks else None
        self._landmarks_at = -1
        self.last_metrics: dict[str, float] = {}
        self._planned_env_steps = 0  # env steps flown by the planned low level, which has no learner to count them
        losses = LOSS_KEYS[:1 + config.uses_adjacency + config.uses_landmarks]
        self._losses = LossWindow(losses)
        self._last_losses = {f"{DIAG_PREFIX}{key}": float("nan") for key in losses}

    @classmethod
    def for_task(cls, task: TaskConfig, config: HierarchyConfig, core: GridCore,
                 device: torch.device | str = "cpu") -> HierarchicalAgent:
        """The agent for ``task``, its layout read off ``core``'s observation."""
        spec = ObsSpec.from_space(core.observation_shape.space())
        return cls(core.map, spec, core.actions, task.global_pool, config, device)

    def learners(self) -> dict[str, DoubleDQN]:
        """Its learners by level name, the low level (which updates most) first."""
        return {"low": self.low, "high": self.high}

    # ------------------------------------------------------------------ episode bookkeeping

    def option_state(self, state: GridState) -> OptionState:
        """The per-env option bookkeeping of ``state`` (each env's subgoal, whether it is returning, whether
        it needs a decision). A wrapper that flies the subgoals itself reads it and sets ``needs_decision``
        (see ``act(expire_options=False)``)."""
        ctx, new = self._options.of(state)
        if new and self._return_rule(state):
            self._loss_battery_scale = float(state.config.battery_range[1])
        return ctx

    def _new_option_state(self, state: GridState) -> OptionState:
        return OptionState(state.num_envs, self.high_spec, state.config.battery_range[1] + 2)

    def begin_episodes(self, state: GridState, envs: np.ndarray) -> None:
        ctx = self.option_state(state)
        ctx.needs_decision[envs] = True
        ctx.decided[envs] = False
        ctx.returning[envs] = False
        ctx.option_steps[envs] = 0
        ctx.option_return[envs] = 0.0
        ctx.trajectory[envs, 0] = state.pos[envs]
        ctx.length[envs] = 1
        if ctx.hindsight is not None:
            ctx.hindsight.count[envs] = 0

    # ------------------------------------------------------------------ acting

    def act(self, obs: dict[str, np.ndarray], state: GridState, explore: bool = False, *,
            expire_options: bool = True) -> np.ndarray:
        """One action per env. ``expire_options=False`` leaves the re-decision rule to the caller (a
        wrapper that flies subgoals itself sets ``needs_decision`` on its own schedule)."""
        ctx = self.option_state(state)
        live = live_envs(state)
        budget = remaining_budget(state)
        returns = self._return_rule(state)
        # Options also expire here, not only in observe(): evaluation never calls observe(), and without
        # this a greedy high level would pick one subgoal per episode.
        if expire_options:
            expired = ~ctx.needs_decision & ~ctx.returning & ((state.pos == ctx.subgoal)
                                                              | (ctx.acted >= ctx.limit))
            self._end_options(ctx, np.flatnonzero(expired & live), state.pos, ctx.acted)
        if returns:
            # An option that reaches the return threshold ends with the flight home (and so does the episode).
            forced = ~ctx.returning & live & self.masker.must_return(state.pos, budget)
            if forced.any():
                self._begin_return(ctx, np.flatnonzero(forced), state.pos)
        # Envs whose episode has ended (evaluation leaves them idle) make no decisions.
        rows = np.flatnonzero(ctx.needs_decision & live)
        if len(rows):
            high_obs = subset(obs, self.high_spec.names, rows)
            mask = self.decision_mask(state.pos[rows], budget[rows], returns)
            if self._hard_adjacency():
                mask &= self._hard_mask(high_obs)
            # HRGL plans before it picks: the selection form's penalty needs the pseudo-landmark.
            pseudo = (self._pseudo_landmarks(rows, state.pos[rows], high_obs, state, ctx)
                      if self.config.uses_landmarks else None)
            if explore and self.env_steps < self.config.random_subgoal_steps:
                choice = self._random_choice(self._within_reach(mask, state.pos[rows]))
            else:
                choice = self.high.act(high_obs, explore, mask, bias=self._selection_bias(high_obs, pseudo))
            self._start_options(ctx, rows, choice, high_obs, state.pos[rows], pseudo)
        low_obs = self._low_obs(obs, state.pos, ctx)
        low_mask = self._low_mask(state)
        if self.config.low_level == "planned":
            low_choice = self._planned_steps(ctx, state, low_mask)
        else:
            low_choice = self.low.act(low_obs, explore, low_mask)
        actions = self.low_actions[low_choice]
        ctx.scripted = ctx.returning & (state.pos == ctx.subgoal)
        if self.config.scripted_return:
            ctx.scripted = ctx.returning.copy()
            if ctx.scripted.any():
                home = np.flatnonzero(ctx.scripted)
                actions[home] = self.masker.home_step(state.pos[home], self._view_gains(ctx, state, home))
        actions[ctx.returning & (state.pos == ctx.subgoal)] = self.land_index
        ctx.last_low_obs = {k: v.copy() for k, v in low_obs.items()}
        ctx.last_low_action = low_choice
        ctx.last_pos = state.pos.copy()
        ctx.acted += 1
        return actions

    def _view_gains(self, ctx: OptionState, state: GridState, rows: np.ndarray) -> np.ndarray:
        """(len(rows), A) uncovered targets the camera would see after each action: the flight home takes the
        shortest path that sees the most on the way, as the planners' does."""
        if ctx.sensor is None:
            ctx.sensor = sensor_cells(state.map, state.config, state.coverage)
        seen = ctx.sensor[self.masker.next_cell[state.pos[rows]]]  # (R, A, F) padded cells
        return state.coverage.count_uncovered(rows, seen).astype(np.float64)

    def _planned_steps(self, ctx: OptionState, state: GridState, low_mask: np.ndarray | None) -> np.ndarray:
        """(N,) low-level action indices of the planned low level (``low_level = "planned"``): one allowed step
        down the current subgoal's BFS field (the home field while returning), seeing the most on the way. A row
        with no such step (on its subgoal, or cut off from it) takes its first allowed action, which the
        option's end then replaces."""
        pos = state.pos
        subgoal = np.minimum(ctx.hl_action, self.subgoals.num_subgoals - 1)[:, None]
        nxt = self.masker.next_cell[pos][:, self.low_actions]  # (N, A_low)
        home = ctx.returning[:, None]
        here = np.where(ctx.returning, self.masker.home_dist[pos], self._subgoal_dist[subgoal[:, 0], pos])
        after = np.where(home, self.masker.home_dist[nxt], self._subgoal_dist[subgoal, nxt])
        gains = self._view_gains(ctx, state, np.arange(len(pos)))[:, self.low_actions]
        choice = self.masker.descend(pos, here, after, gains, self.low_actions, allowed=low_mask)
        fallback = np.argmax(low_mask, axis=1) if low_mask is not None else np.zeros(len(pos), dtype=np.int64)
        return np.where(choice >= 0, choice, fallback).astype(np.int64)

    def _within_reach(self, mask: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """``mask`` narrowed to the subgoals within k BFS steps of ``pos`` where any is (``random_subgoal_reach``)."""
        if not self.config.random_subgoal_reach:
            return mask
        near = mask.copy()
        trip = self._subgoal_dist[:, pos].T  # (N, n) moves from pos to each subgoal
        near[:, :self.subgoals.num_subgoals] &= trip <= self.config.subgoal_horizon
        return np.where(near.any(axis=1, keepdims=True), near, mask)

    def _random_choice(self, mask: np.ndarray) -> np.ndarray:
        """A uniform pick among each row's allowed high-level actions (the prefill's exploration)."""
        scores = self._prefill_rng.random(mask.shape) * mask
        return np.argmax(scores, axis=1).astype(np.int64)

    def _end_options(self, ctx: OptionState, rows: np.ndarray, pos: np.ndarray, lengths: np.ndarray) -> None:
        """Subgoal options of ``rows`` ended by arrival or by the horizon: tally them and ask for a decision."""
        ctx.needs_decision[rows] = True
        rows = rows[ctx.decided[rows]]
        if len(rows):
            ctx.tally.record_options(lengths[rows], pos[rows] == ctx.subgoal[rows], ctx.decision_distance[rows])

    def _begin_return(self, ctx: OptionState, rows: np.ndarray, pos: np.ndarray) -> None:
        """Switch ``rows`` to the flight home inside their current option (no new high-level decision)."""
        ctx.returning[rows] = True
        ctx.subgoal[rows] = self.subgoals.nearest_landing[pos[rows]]
        ctx.needs_decision[rows] = False

    def _start_options(self, ctx: OptionState, rows: np.ndarray, choice: np.ndarray,
                       high_obs: dict[str, np.ndarray], pos: np.ndarray, pseudo: np.ndarray | None) -> None:
        land = choice == self.subgoals.land_action
        target = self.subgoals.cells[np.minimum(choice, self.subgoals.num_subgoals - 1)]
        ctx.subgoal[rows] = np.where(land, self.subgoals.nearest_landing[pos], target)
        distance = self._subgoal_dist[np.minimum(choice, self.subgoals.num_subgoals - 1), pos].astype(np.int64)
        ctx.decision_distance[rows] = np.where(land, -1, distance)
        ctx.limit[rows] = self._option_limit(np.where(land, 0, distance))
        ctx.tally.record_decisions(distance[~land])
        ctx.hl_action[rows] = choice
        ctx.returning[rows] = land
        ctx.option_steps[rows] = 0
        ctx.acted[rows] = 0
        ctx.option_return[rows] = 0.0
        ctx.needs_decision[rows] = False
        ctx.decided[rows] = True
        for key, value in high_obs.items():
            ctx.hl_obs[key][rows] = value
        if pseudo is not None:
            ctx.pseudo[rows] = pseudo

    def _option_limit(self, distance: np.ndarray) -> np.ndarray:
        """Steps after which options toward subgoals ``distance`` BFS steps away end unarrived (``option_limit``)."""
        k = self.config.subgoal_horizon
        if self.config.option_limit == "reach":  # a subgoal cut off from the UAV keeps k
            return np.maximum(k, 2 * np.where(distance >= UNREACHABLE, 0, distance))
        return np.full(len(distance), k, dtype=np.int64)

    def _return_rule(self, state: GridState) -> bool:
        """Whether the task masks by return feasibility: then subgoals must fit the battery and options end
        with the flight home when the budget demands it."""
        return state.config.action_mask == "return"

    def decision_mask(self, pos: np.ndarray, budget: np.ndarray | None = None, returns: bool = False) -> np.ndarray:
        """Valid high-level actions: every subgoal but the cell the UAV stands on, and return-and-land.

        Without the first rule a greedy high level can pick the subgoal it already reached again and again,
        each option ending after one step, and the UAV stays put for the rest of the episode. With
        ``returns`` (the task's ``return`` mask rule) a subgoal must also fit the battery: flying there and
        then home and landing, with the return threshold not yet reached on arrival
        (``budget - dist(pos, g) >= reserve(g) + 2``, :meth:`ActionMasker.must_return`); without
        ``voluntary_return``, return-and-land is left only where no subgoal fits."""
        n = self.subgoals.num_subgoals
        mask = np.ones((len(pos), self.subgoals.num_actions), dtype=bool)
        mask[:, :n] = self.subgoals.cells[None, :] != pos[:, None]
        if returns and budget is not None:
            left = np.floor(np.asarray(budget, dtype=np.float64)).astype(np.int64)[:, None]
            trip = self._subgoal_dist[:, pos].T.astype(np.int64)  # (N, n): moves from pos to each subgoal
            mask[:, :n] &= left - trip >= self._subgoal_reserve[None, :] + 2
            if not self.config.voluntary_return:
                mask[:, n] = ~mask[:, :n].any(axis=1)
        return mask

    def _low_mask(self, state: GridState) -> np.ndarray | None:
        """The task's action mask over the low level's actions (None when the task masks nothing)."""
        if state.config.action_mask == "none":
            return None
        mask = state.action_masks()[:, self.low_actions]
        mask[~mask.any(axis=1)] = True  # only LAND allowed: the hierarchy lands or flies home itself
        return mask

    def _low_obs(self, obs: dict[str, np.ndarray], pos: np.ndarray, ctx: OptionState) -> dict[str, np.ndarray]:
        return {"local": obs["local"], "battery": obs["battery"],
                "goal": self.goal_features(pos, ctx.subgoal, ctx.returning)}

    def goal_features(self, cells: np.ndarray, goals: np.ndarray, returning: np.ndarray | bool) -> np.ndarray:
        """The low level's goal input: the offset to the subgoal over the map size, the same offset over
        the local crop's half-size clipped to [-1, 1], its signs, and the return flag. The saturated and
        sign terms give the MLP a goal signal as strong as the ~1,000 map inputs beside it."""
        w = self.shape[1]
        dr = (goals // w - cells // w).astype(np.float32)
        dc = (goals % w - cells % w).astype(np.float32)
        feat = np.empty((len(cells), GOAL_FEATURES), dtype=np.float32)
        feat[:, 0] = dr * self._scale
        feat[:, 1] = dc * self._scale
        feat[:, 2] = np.clip(dr * self._near, -1.0, 1.0)
        feat[:, 3] = np.clip(dc * self._near, -1.0, 1.0)
        feat[:, 4] = np.sign(dr)
        feat[:, 5] = np.sign(dc)
        feat[:, 6] = returning
        return feat

    # ------------------------------------------------------------------ learning

    def observe(self, obs: dict[str, np.ndarray], actions: np.ndarray, result: StepResult,
                next_obs: dict[str, np.ndarray], state: GridState) -> None:
        """Store the low level's transitions and the high level's finished options."""
        ctx = self.option_state(state)
        pos = state.pos
        arrived = pos == ctx.subgoal
        intrinsic = self._intrinsic(pos, ctx.subgoal, arrived)
        learned = ~ctx.scripted
        if self.config.low_level == "planned":  # nothing to learn below: count the steps the schedules read
            self._planned_env_steps += int(learned.sum())
            learned = np.zeros_like(learned)
        next_low = self._low_obs(next_obs, pos, ctx)
        rows = np.flatnonzero(learned)
        if len(rows):
            before = subset(ctx.last_low_obs, LOW_KEYS, rows)
            after = subset(next_low, LOW_KEYS, rows)
            next_mask = self._low_mask(state)
            next_mask = None if next_mask is None else next_mask[rows]
            self.low.observe(before, ctx.last_low_action[rows], intrinsic[rows], after,
                             (arrived | result.terminated)[rows], next_mask=next_mask)
            if self.config.hindsight:
                recorded = next_mask if next_mask is not None else np.ones((len(rows), len(self.low_actions)), bool)
                self._history(ctx).record(rows, before, after, ctx.last_pos[rows], pos[rows],
                                          ctx.last_low_action[rows], recorded)
        gamma = self.high.config.gamma
        ctx.option_return += (gamma ** ctx.option_steps) * result.reward
        if self.config.intra_option:
            self._inner(ctx).record(ctx.option_steps, result.reward, next_obs)
        ctx.option_steps += 1
        episode_over = result.terminated | result.truncated
        expired = ~ctx.returning & ~episode_over & (arrived | (ctx.option_steps >= ctx.limit))
        self._end_options(ctx, np.flatnonzero(expired), pos, ctx.option_steps)
        ended = episode_over | expired
        self._record_trajectories(ctx, pos, result)
        if self.rnd is not None:
            self._offer_target_states(pos, state)
        if ended.any():
            finished = np.flatnonzero(ended)
            if self.config.hindsight:
                self._relabel(ctx, finished, pos, result)
            self._finish_options(ctx, finished, next_obs, result, state)

    def _inner(self, ctx: OptionState) -> InnerSteps:
        if ctx.inner is None:
            ctx.inner = InnerSteps.allocate(ctx.n, self.config.subgoal_horizon, self.high_spec)
        return ctx.inner

    def _history(self, ctx: OptionState) -> OptionHistory:
        if ctx.hindsight is None:
            local_shape = self.low_spec["local"].shape
            ctx.hindsight = OptionHistory.allocate(ctx.n, self.config.subgoal_horizon, local_shape,
                                                    len(self.low_actions))
        return ctx.hindsight

    def _relabel(self, ctx: OptionState, rows: np.ndarray, pos: np.ndarray, result: StepResult) -> None:
        """Store the finished options' steps again with the cell each option actually ended in as its goal
        (hindsight relabelling, HER's "final" strategy), so failed options still teach goal reaching."""
        history = self._history(ctx)
        counts = history.count[rows]
        history.count[rows] = 0
        steps = np.arange(history.local.shape[1])
        valid = steps[None, :] < counts[:, None]
        if not valid.any():
            return
        env_rows = np.repeat(rows, counts)
        goal = pos[env_rows]
        before_pos = history.pos[rows][valid]
        after_pos = history.next_pos[rows][valid]
        reached = after_pos == goal
        before = {"local": history.local[rows][valid], "battery": history.battery[rows][valid],
                  "goal": self.goal_features(before_pos, goal, False)}
        after = {"local": history.next_local[rows][valid], "battery": history.next_battery[rows][valid],
                 "goal": self.goal_features(after_pos, goal, False)}
        reward = self._intrinsic(after_pos, goal, reached)
        # Relabels are not new experience: they do not advance the env-step count the schedules read.
        self.low.observe(before, history.action[rows][valid], reward, after, reached,
                         next_mask=history.next_mask[rows][valid], env_steps=0)

    def _intrinsic(self, pos: np.ndarray, subgoal: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        w = self.shape[1]
        pr, pc = cell_of(pos, w)
        gr, gc = cell_of(subgoal, w)
        distance = np.sqrt((pr - gr) ** 2 + (pc - gc) ** 2) * self._scale
        return (-distance + self.config.arrival_bonus * arrived).astype(np.float32)

    def _finish_options(self, ctx: OptionState, rows: np.ndarray, next_obs: dict[str, np.ndarray],
                        result: StepResult, state: GridState) -> None:
        ctx.needs_decision[rows] = True
        rows = rows[ctx.decided[rows]]  # a flight home begun before any decision is no high-level option
        if not len(rows):
            return
        gamma = self.high.config.gamma
        write = self.high.replay.next_rows(len(rows))
        self._pseudo_side[write] = ctx.pseudo[rows]
        next_mask = self.decision_mask(state.pos[rows], remaining_budget(state)[rows], self._return_rule(state))
        self.high.observe(subset(ctx.hl_obs, self.high_spec.names, rows), ctx.hl_action[rows],
                          ctx.option_return[rows], subset(next_obs, self.high_spec.names, rows),
                          result.terminated[rows], discount=gamma ** ctx.option_steps[rows].astype(np.float64),
                          next_mask=next_mask)
        if self.config.intra_option:
            self._store_intra_option(ctx, rows, next_obs, result, next_mask)

    def _store_intra_option(self, ctx: OptionState, rows: np.ndarray, next_obs: dict[str, np.ndarray],
                            result: StepResult, next_mask: np.ndarray) -> None:
        """The finished subgoal options' intermediate SMDP transitions (``intra_option``)."""
        keep = ~ctx.returning[rows] & (ctx.option_steps[rows] <= self.config.subgoal_horizon)
        picked = np.flatnonzero(keep)
        if not len(picked):
            return
        lengths = ctx.option_steps[rows[picked]].astype(np.int64)
        env, _, obs, returns, discount = self._inner(ctx).transitions(rows[picked], lengths, self.high.config.gamma)
        if not len(env):
            return
        index = np.repeat(picked, np.maximum(lengths - 1, 0))  # each transition's row among ``rows``
        self._pseudo_side[self.high.replay.next_rows(len(env))] = np.nan  # no pseudo-landmark was planned there
        self.high.observe(obs, ctx.hl_action[env], returns, subset(next_obs, self.high_spec.names, env),
                          result.terminated[env], discount=discount, next_mask=next_mask[index], env_steps=0)

    def _record_trajectories(self, ctx: OptionState, pos: np.ndarray, result: StepResult) -> None:
        if self.adjacency is None:
            return
        room = ctx.length < ctx.max_len
        idx = np.flatnonzero(room)
        ctx.trajectory[idx, ctx.length[idx]] = pos[idx]
        ctx.length[idx] += 1
        ended = np.flatnonzero(result.terminated | result.truncated)
        if len(ended):
            self.adjacency.observe([ctx.trajectory[i, :ctx.length[i]] for i in ended.tolist()],
                                   self.high.env_steps)

    def update(self) -> dict[str, float] | None:
        """Run the gradient updates both levels (and psi, RND) owe; returns merged metrics or None."""
        metrics: dict[str, float] = {}
        low = self.low.maybe_update()
        if low:
            metrics.update({f"low/{k}": v for k, v in low.items()})
        if self.adjacency is not None:
            trained = self.adjacency.maybe_train(self.env_steps)
            if trained:
                metrics.update({f"adjacency/{k}": v for k, v in trained.items()})
        if self.config.uses_landmarks:
            self._refresh_coverage_landmarks()
        if not self.config.uses_adjacency:
            high = self.high.maybe_update()
        elif self.config.selection_penalty:
            high = self.high.maybe_update(self._reported_losses, self._argmax_bias)
        else:
            high = self.high.maybe_update(self._high_extra_loss)
        if high:
            metrics.update({f"high/{k}": v for k, v in high.items()})
            self._losses.add(high)
        if metrics:
            self.last_metrics = metrics
        return metrics or None

    # ------------------------------------------------------------------ diagnostics

    def read_diagnostics(self, state: GridState) -> dict[str, float]:
        """What the mechanisms did in the episodes played on ``state`` (an evaluation core): the keys of
        :mod:`~hrgl_bench.agents.hierarchy.diagnostics`, the high level's losses since the previous read (the
        latest window's again when no update came in between), and psi's balanced accuracy now. The same keys
        at every call, NaN where nothing was measured."""
        ctx = self.option_state(state)
        out = ctx.tally.summary()
        if self.config.uses_landmarks:
            out.update(ctx.tally.landmark_summary())
        losses = self._losses.read()
        if any(np.isfinite(v) for v in losses.values()):
            self._last_losses = losses
        out.update(self._last_losses)
        if self.adjacency is not None:
            out[f"{DIAG_PREFIX}psi_accuracy"] = self.psi_accuracy()
        return out

    def psi_accuracy(self) -> float:
        """psi's balanced accuracy against BFS distance <= k on the true map (NaN before psi first trains), on the
        same fixed pairs at every call so that a curve compares like with like."""
        if not self._psi_ready():
            return float("nan")
        return adj.adjacency_accuracy(self.adjacency.network, self.map, self.adjacency.config.k_steps, rng=0,
                                      epsilon=self.adjacency.epsilon)

    # ------------------------------------------------------------------ inspection (videos, logs, transfer)

    def current_subgoals(self, state: GridState) -> np.ndarray:
        """Each env's current subgoal as a flat cell index, shape (N,); the landing cell while returning."""
        return self.option_state(state).subgoal.copy()

    def returning(self, state: GridState) -> np.ndarray:
        """Whether each env's current option is return-and-land, shape (N,)."""
        return self.option_state(state).returning.copy()

    def current_landmarks(self, state: GridState, env: int = 0) -> np.ndarray:
        """HRGL's landmarks for ``env`` as flat cells: the coverage landmarks, then that env's target landmarks
        (best first), as the next decision would plan over them; empty for HRL and ACHMP."""
        if not self.config.uses_landmarks:
            return np.empty(0, dtype=np.int64)
        cfg = self.config.landmarks
        cells = [self._coverage_landmarks] if cfg.use_coverage else []
        if cfg.use_target:
            cells.append(self._target_queue.top_where(state.coverage.uncovered_blocks(env), cfg.target_landmarks))
        return np.concatenate(cells).astype(np.int64) if cells else np.empty(0, dtype=np.int64)

    # ------------------------------------------------------------------ state

    @property
    def env_steps(self) -> int:
        """Env steps of training flown by the low level (the scripted flight home not counted)."""
        return self.low.env_steps + self._planned_env_steps

    @property
    def gradient_updates(self) -> int:
        return self.low.updates + self.high.updates

    def state_dict(self) -> dict[str, Any]:
        state = {"high": self.high.state_dict(), "low": self.low.state_dict(),
                 "pseudo_side": self._pseudo_side.copy(), "coverage_landmarks": self._coverage_landmarks.copy(),
                 "landmarks_at": self._landmarks_at, "planned_env_steps": self._planned_env_steps}
        if self.adjacency is not None:
            state["adjacency"] = self.adjacency.state_dict()
        if self.rnd is not None:
            state["rnd"] = {"module": self.rnd.state_dict(), "optimizer": self.rnd.optimizer.state_dict(),
                            "pending": [c.copy() for c in self._rnd_cells],
                            "target_queue": self._target_queue.state_dict()}
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.high.load_state_dict(state["high"])
        self.low.load_state_dict(state["low"])
        self._pseudo_side[:] = state["pseudo_side"]
        self._coverage_landmarks = np.asarray(state["coverage_landmarks"], dtype=np.int64)
        self._landmarks_at = int(state["landmarks_at"])
        self._planned_env_steps = int(state.get("planned_env_steps", 0))  # absent before the planned low level
        if self.adjacency is not None:
            self.adjacency.load_state_dict(state["adjacency"])
        if self.rnd is not None:
            self.rnd.load_state_dict(state["rnd"]["module"])
            self.rnd.optimizer.load_state_dict(state["rnd"]["optimizer"])
            self._rnd_cells = [np.asarray(c, dtype=np.int64) for c in state["rnd"].get("pending", [])]
            if "target_queue" in state["rnd"]:  # checkpoints written before the queue was run-wide have none
                self._target_queue.load_state_dict(state["rnd"]["target_queue"])
