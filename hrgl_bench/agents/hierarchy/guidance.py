"""The ACHMP and HRGL parts of :class:`~hrgl_bench.agents.hierarchy.agent.HierarchicalAgent`: the adjacency
and landmark losses on the high level, the hard adjacency mask, and HRGL's landmarks (target states offered to
the run's novelty queue, coverage landmarks, and the pseudo-landmark planned at each decision).

:class:`Guidance` is mixed into the agent and reads the agent's attributes: ``config``, ``shape``, ``subgoals``,
``high``, ``low``, ``adjacency`` (None for HRL), ``rnd`` (None but for HRGL), the subgoal geometry ``_norm`` and
``_subgoal_rc``, ``_loss_battery_scale`` and ``decision_mask``; it owns the landmark state ``_pseudo_side``,
``_coverage_landmarks``, ``_landmarks_at``, ``_rnd_cells`` and ``_target_queue`` that the agent allocates
and checkpoints.
"""

from __future__ import annotations

import numpy as np
import torch

from hrgl_bench.agents.base import GridState
from hrgl_bench.agents.hierarchy import adjacency as adj
from hrgl_bench.agents.hierarchy import landmarks as lm
from hrgl_bench.agents.hierarchy.options import OptionState
from hrgl_bench.maps.gridmap import cell_of


class Guidance:
    """ACHMP's and HRGL's additions to the hierarchy (see the module docstring for what it reads)."""

    # ------------------------------------------------------------------ ACHMP

    def _psi_ready(self) -> bool:
        return self.adjacency is not None and self.adjacency.epochs_trained > 0

    def _hard_adjacency(self) -> bool:
        return self.config.adjacency_mode == "hard" and self._psi_ready()

    def _embed_rc(self, rc: np.ndarray) -> torch.Tensor:
        """psi of (row, col) cell coordinates, which may lie between cells."""
        with torch.no_grad():
            return self.adjacency.network.embed_positions(np.asarray(rc, dtype=np.float32), self.shape)

    def _psi_subgoals(self) -> torch.Tensor:
        return self._embed_rc(self._subgoal_rc)

    def _hard_mask(self, high_obs: dict[str, np.ndarray]) -> np.ndarray:
        with torch.no_grad():
            psi_s = self.adjacency.network(torch.from_numpy(np.ascontiguousarray(high_obs["position"])))
        mask = adj.adjacency_mask(psi_s, self._psi_subgoals(), self.adjacency.epsilon)
        full = np.ones((len(psi_s), self.subgoals.num_actions), dtype=bool)  # return-and-land stays valid
        full[:, : self.subgoals.num_subgoals] = mask.numpy()
        return full

    def _high_extra_loss(self, batch, q_all: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        zero = q_all.sum() * 0.0
        if not self._psi_ready():
            return zero, {}
        # psi, RND and the landmark tables live on the CPU; the loss is built there (.cpu() is differentiable)
        # and handed back on the Q-network's device.
        device = q_all.device
        q_all = q_all.cpu()
        position = batch.obs["position"].cpu()
        battery = batch.obs["battery"].cpu() if "battery" in batch.obs else None
        temperature = self.high.config.temperature
        eps = self.adjacency.epsilon
        with torch.no_grad():
            psi_s = self.adjacency.network(position.float())
        # pi is taken over the subgoals the high level may pick there: return-and-land and the subgoal
        # under the UAV are left out of the softmax. Were return-and-land in it unpenalised, the loss
        # would lower every subgoal's Q against it and the greedy policy would land at once.
        psi_g = self._psi_subgoals()
        valid = self._loss_mask(position, battery)
        total, metrics = zero.cpu(), {}
        if self.config.lambda_adj > 0 and self.config.adjacency_mode == "soft":
            l_adj = adj.adjacency_loss(q_all, temperature, psi_s, psi_g, eps, valid)
            total = total + self.config.lambda_adj * l_adj
            metrics["loss_adj"] = float(l_adj.detach())
        if self.config.uses_landmarks and self.config.lambda_lm > 0:
            pseudo = torch.from_numpy(self._pseudo_side[batch.indices])
            has = ~torch.isnan(pseudo[:, 0])
            if has.any():
                l_lm = self._landmark_loss(q_all[has], pseudo[has], psi_g, temperature, eps, valid[has])
                total = total + self.config.lambda_lm * l_lm
                metrics["loss_lm"] = float(l_lm.detach())
        return total.to(device), metrics

    # ------------------------------------------------------------------ the selection form (loss_form)

    def _hinge_penalty(self, origin_norm: torch.Tensor, weight: float) -> torch.Tensor:
        """(B, A) ``weight * max(0, ||psi(origin) - psi(g)|| - eps)`` for each subgoal g; 0 for return-and-land."""
        with torch.no_grad():
            psi_o = self.adjacency.network(origin_norm.float())
            hinge = torch.clamp(adj.pairwise_distances(psi_o, self._psi_subgoals()) - self.adjacency.epsilon, min=0.0)
        penalty = torch.zeros(hinge.shape[0], self.subgoals.num_actions, dtype=hinge.dtype)
        penalty[:, : self.subgoals.num_subgoals] = weight * hinge
        return penalty

    def _selection_penalty(self, position: np.ndarray | torch.Tensor, pseudo: np.ndarray | None) -> torch.Tensor:
        """(B, A) ``lambda_adj h_adj(s, g) + lambda_lm h_lm(pseudo(s), g)``, the landmark term where ``pseudo`` has
        a pseudo-landmark (not NaN)."""
        position = torch.as_tensor(np.asarray(position, dtype=np.float32))
        penalty = self._hinge_penalty(position, self.config.lambda_adj)
        if pseudo is not None and self.config.uses_landmarks and self.config.lambda_lm > 0:
            has = ~np.isnan(pseudo[:, 0])
            if has.any():
                penalty[torch.from_numpy(has)] += self._hinge_penalty(torch.from_numpy(pseudo[has]),
                                                                      self.config.lambda_lm)
        return penalty

    def _selection_bias(self, high_obs: dict[str, np.ndarray], pseudo: np.ndarray | None) -> np.ndarray | None:
        """The score offset the high level picks with under ``loss_form = 'selection'`` (None otherwise, and before
        psi first trains)."""
        if not self.config.selection_penalty or not self._psi_ready():
            return None
        return (-self._selection_penalty(high_obs["position"], pseudo)).numpy()

    def _argmax_bias(self, batch) -> torch.Tensor | None:
        """The Double-DQN target's argmax offset in s' under the selection form: the adjacency term."""
        if not self._psi_ready():
            return None
        return -self._hinge_penalty(batch.next_obs["position"].cpu(), self.config.lambda_adj)

    def _reported_losses(self, batch, q_all: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        """The selection form adds nothing to the TD loss; L_adj and L_lm under softmax(Q/T) are still computed,
        without gradient, so its diagnostics read like the 'q' form's."""
        with torch.no_grad():
            _, metrics = self._high_extra_loss(batch, q_all.detach())
        return q_all.sum() * 0.0, metrics

    def _landmark_loss(self, q, pseudo_norm, psi_g, temperature, eps, valid) -> torch.Tensor:
        if self.config.landmarks.loss_space == "cell":
            # Squared cell distance: the margin is the pseudo-landmark step itself, squared.
            margin = float(self.config.landmarks.pseudo_step * self.subgoals.pool) ** 2
            pseudo_cells = pseudo_norm * torch.from_numpy(self._norm)
            return lm.landmark_loss(q, temperature, None, None, margin, valid, space="cell",
                                    pseudo_cells=pseudo_cells, subgoal_cells=torch.from_numpy(self._subgoal_rc))
        with torch.no_grad():
            psi_pseudo = self.adjacency.network(pseudo_norm)
        return lm.landmark_loss(q, temperature, psi_pseudo, psi_g, eps, valid)

    def _loss_mask(self, position: torch.Tensor, battery: torch.Tensor | None = None) -> torch.Tensor:
        """(B, A) bool: the subgoals a state's policy may pick (see :meth:`_decision_mask`), land excluded."""
        rc = torch.round(position.float() * torch.from_numpy(self._norm)).long()
        cells = (rc[:, 0] * self.shape[1] + rc[:, 1]).numpy()
        budget = None
        if self._loss_battery_scale is not None and battery is not None:
            budget = np.rint(battery.reshape(-1).numpy() * self._loss_battery_scale)
        mask = self.decision_mask(cells, budget, budget is not None)
        mask[:, self.subgoals.land_action] = False
        # A state whose budget fits no subgoal (the flight home) still needs a policy to weigh: the
        # position-only rule's subgoals.
        none = ~mask.any(axis=1)
        if none.any():
            mask[none] = self.decision_mask(cells[none])
            mask[none, self.subgoals.land_action] = False
        return torch.from_numpy(mask)

    # ------------------------------------------------------------------ HRGL

    def _offer_target_states(self, pos: np.ndarray, state: GridState) -> None:
        """Offer the target cells the UAVs stand on to the run's target-landmark queue (the paper: "whenever the
        UAV visits a new target state"); after each RND update the queue's scores are refreshed, so visited
        cells lose their rank. Planning keeps only the entries whose block is still uncovered in the deciding
        env's episode (:meth:`_pseudo_landmarks`): the camera sees two cells ahead, so by the time the UAV
        stands on a target its own block is mostly covered, and a queue that took only cells of still-uncovered
        blocks stayed empty (on a map pooled by 2, always)."""
        inside = state.coverage.is_target(pos)
        self._rnd_cells.append(pos.copy())
        if len(self._rnd_cells) >= self.config.landmarks.rnd_update_every:
            self.rnd.update(np.concatenate(self._rnd_cells))
            self._rnd_cells = []
            if len(self._target_queue):
                self._target_queue.rescore(self.rnd.novelty(self._target_queue.cells))
        if inside.any():
            self._target_queue.offer(pos[inside], self.rnd.novelty(pos[inside]))

    def _refresh_coverage_landmarks(self) -> None:
        cfg = self.config.landmarks
        if not cfg.use_coverage or not self._psi_ready():
            return
        steps = self.env_steps
        if self._landmarks_at >= 0 and steps - self._landmarks_at < cfg.refresh_every:
            return
        visited = np.flatnonzero(self.adjacency.memory.visited)
        if len(visited) == 0:
            return
        rc = np.stack(cell_of(visited, self.shape[1]), axis=1).astype(np.float32)
        points = self._embed_rc(rc).numpy() if cfg.space == "psi" else rc
        k = min(cfg.coverage_landmarks, len(visited))
        self._coverage_landmarks = visited[lm.farthest_point_sampling(points, k, start=0)]
        self._landmarks_at = steps

    def dynamic_goal_block(self, global_targets: np.ndarray, cell: int) -> int | None:
        """The dynamic goal's global block (a subgoal index) for a UAV at flat ``cell``, from the pooled target
        map ``global_targets`` (gh, gw); None when no target is left uncovered.

        The component's centroid is snapped to the component's block nearest to it: a centroid can fall
        outside a non-convex component, and flooring it (as before) put Mahan's goal in a block with no
        targets, six steps from the north pad."""
        w, pool = self.shape[1], self.subgoals.pool
        goal = lm.dynamic_goal(global_targets, strategy=self.config.landmarks.goal_strategy,
                               position=(cell // w / pool, cell % w / pool), snap_to_component=True)
        if goal is None:
            return None
        return int(round(goal[0])) * self.subgoals.global_shape[1] + int(round(goal[1]))

    def _pseudo_landmarks(self, rows: np.ndarray, pos: np.ndarray, high_obs: dict[str, np.ndarray],
                          state: GridState, ctx: OptionState) -> np.ndarray:
        """Per deciding env, the pseudo-landmark in normalised (row, col), or NaN without guidance."""
        out = np.full((len(rows), 2), np.nan, dtype=np.float32)
        if not self._psi_ready():
            return out
        cfg = self.config.landmarks
        w = self.shape[1]
        pool = self.subgoals.pool
        coverage = state.coverage
        for j, (env, cell) in enumerate(zip(rows.tolist(), pos.tolist(), strict=True)):
            block = self.dynamic_goal_block(high_obs["global"][j, 3], cell)
            if block is None:
                continue
            goal_cell = int(self.subgoals.cells[block])
            ctx.tally.record_goal(high_obs["global"][j, 3].reshape(-1)[block], self._subgoal_dist[block, cell])
            nodes = [cell]
            if cfg.use_coverage:
                nodes += self._coverage_landmarks.tolist()
            if cfg.use_target:
                nodes += self._target_queue.top_where(coverage.uncovered_blocks(env), cfg.target_landmarks).tolist()
            nodes.append(goal_cell)
            rc = np.stack(cell_of(np.array(nodes), w), axis=1).astype(np.float32)
            path = lm.plan_first_landmark(self._embed_rc(rc).numpy(), 0, len(nodes) - 1, cfg.cut_threshold)
            ctx.tally.record_plan(len(path) - 1)
            first = path[1] if len(path) > 1 else path[0]
            pseudo = lm.pseudo_landmark(rc[0], rc[first], cfg.pseudo_step * pool)
            out[j] = np.asarray(pseudo, dtype=np.float32) / self._norm
        return out
