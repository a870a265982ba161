"""Action masks: which actions are allowed in a state, one rule for the grid core, the MuJoCo task, the
planners and the learned agents.

Rules (``TaskConfig.action_mask``):

* ``"none"``: every action is allowed.
* ``"refused"``: the actions the safety controller would refuse are masked (a move into an obstacle, a
  no-fly zone or off the map; LAND off a landing zone).
* ``"return"``: ``"refused"``, and a **return-feasibility** rule: an action is allowed only if a landing
  cell stays reachable with the budget left after it. The budget is the battery, or the steps left before
  ``max_steps`` truncates the episode where that is fewer. After a move to cell ``n`` the budget is
  ``b - 1``; landing there later needs ``home_dist(n)`` moves and one LAND, so the move is allowed when
  ``b - 1 >= home_dist(n) + 1 + margin``. LAND on a landing zone is always allowed. uavSim's later work
  (Theile et al., "Learning to Recharge") masks actions the same way; the greedy planner's return rule is
  this rule with its safety margin.

The rule keeps at least one action per state: from any cell with ``b >= home_dist + 1`` a neighbour one
step closer to home stays allowed, and a row that would have none falls back to the moves one step closer to
home (and LAND on a landing cell), then to the non-refused actions, then to all of them. On the grid such a row
is an episode started with too little budget to get anywhere; in the MuJoCo task, whose budget is the energy left
priced at the measured cost of a move, a move that costs more than expected can leave a UAV one move short, and
heading home is then still the best it can do.

``home_dist`` is the 4-connected BFS distance to the nearest landing cell over the cells that can be flown
(:func:`~hrgl_bench.maps.graph.bfs_distances`), computed once per map.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from hrgl_bench.envs.config import MOVES, Action
from hrgl_bench.maps.graph import bfs_distances, map_graph
from hrgl_bench.maps.gridmap import GridMap

MaskRule = Literal["none", "refused", "return"]
MASK_RULES: tuple[str, ...] = ("none", "refused", "return")

def home_distances(gmap: GridMap) -> np.ndarray:
    """``(H*W,)`` int32 moves to the nearest landing cell (:data:`~hrgl_bench.maps.graph.UNREACHABLE` where
    none is reachable)."""
    return bfs_distances(map_graph(gmap), np.flatnonzero(gmap.landing))


@dataclass(frozen=True, eq=False)
class ActionMasker:
    """The mask of one rule for one map and action set: ``masker(pos, budget) -> (N, A) bool``."""

    rule: MaskRule
    next_cell: np.ndarray
    """(H*W, A) the cell each action leads to (the same cell when refused, for HOVER and LAND)."""
    refused: np.ndarray
    """(H*W, A) bool: the safety controller refuses the action there."""
    lands: np.ndarray
    """(H*W, A) bool: the action lands there."""
    home_dist: np.ndarray
    """(H*W,) int32 moves to the nearest landing cell."""
    margin: int = 0
    """Extra budget units kept in reserve by the return rule (the planners keep 1)."""

    def __post_init__(self) -> None:
        # Per (cell, action) tables, so a mask is two gathers and a compare (the single env asks every step).
        object.__setattr__(self, "_not_refused", ~self.refused)
        object.__setattr__(self, "_reserve_next", self.reserve(self.next_cell))
        closer = self.home_dist[self.next_cell] < self.home_dist[:, None]
        object.__setattr__(self, "_homeward", ~self.refused & (self.lands | closer))

    @classmethod
    def for_map(cls, gmap: GridMap, actions: tuple[Action, ...], rule: MaskRule = "return",
                margin: int = 0) -> ActionMasker:
        if rule not in MASK_RULES:
            raise ValueError(f"action_mask must be one of {MASK_RULES}, got {rule!r}")
        if margin < 0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        next_cell, refused, lands = move_tables(gmap, actions)
        return cls(rule, next_cell, refused, lands, home_distances(gmap), margin)

    @property
    def num_actions(self) -> int:
        return self.next_cell.shape[1]

    def reserve(self, cells: np.ndarray) -> np.ndarray:
        """Budget a UAV standing on ``cells`` must still hold to get home and land: ``home_dist + 1 + margin``
        (int64, so an unreachable cell's reserve cannot overflow)."""
        return self.home_dist[cells].astype(np.int64) + 1 + self.margin

    def __call__(self, pos: np.ndarray, budget: np.ndarray) -> np.ndarray:
        """(N, A) bool allowed actions for UAVs on flat cells ``pos`` with ``budget`` actions left."""
        pos = np.asarray(pos, dtype=np.int64).reshape(-1)
        if self.rule == "none":
            return np.ones((len(pos), self.num_actions), dtype=bool)
        fallback = self._not_refused[pos]
        if self.rule == "refused":
            return fallback
        left = np.floor(np.asarray(budget, dtype=np.float64)).astype(np.int64).reshape(-1, 1) - 1
        allowed = fallback & (self.lands[pos] | (left >= self._reserve_next[pos]))
        stuck = ~allowed.any(axis=1)
        if stuck.any():
            allowed[stuck] = self._homeward[pos[stuck]]
            empty = ~allowed.any(axis=1)
            allowed[empty] = fallback[empty]
            empty = ~allowed.any(axis=1)
            allowed[empty] = True
        return allowed

    def mask_one(self, pos: int, budget: float) -> np.ndarray:
        """(A,) bool: :meth:`__call__` for one UAV with Python scalars (the single env's per-step path)."""
        if self.rule == "none":
            return np.ones(self.num_actions, dtype=bool)
        fallback = self._not_refused[pos]
        if self.rule == "refused":
            return fallback.copy()
        allowed = fallback & (self.lands[pos] | (int(budget // 1) - 1 >= self._reserve_next[pos]))
        if not allowed.any():
            for rescue in (self._homeward[pos], fallback):
                if rescue.any():
                    return rescue.copy()
            allowed = np.ones(self.num_actions, dtype=bool)
        return allowed

    def must_return(self, pos: np.ndarray, budget: np.ndarray) -> np.ndarray:
        """(N,) bool: the budget no longer allows a step away from home and back, so the UAV must fly home
        now (``budget < reserve(pos) + 2``: one move further out costs two units of the way back)."""
        pos = np.asarray(pos, dtype=np.int64).reshape(-1)
        left = np.floor(np.asarray(budget, dtype=np.float64)).astype(np.int64).reshape(-1)
        return left < self.reserve(pos) + 2

    def home_step(self, pos: np.ndarray, gains: np.ndarray | None = None) -> np.ndarray:
        """(N,) the action index that flies one cell closer to home (LAND on a landing cell): among the
        non-refused moves whose next cell has a smaller home distance, the one with the largest ``gains``
        (N, A) (e.g. the uncovered targets its camera would see, as the planners choose), ties and
        ``gains=None`` going to the first in the action set's order."""
        pos = np.asarray(pos, dtype=np.int64).reshape(-1)
        # No closer move (a cell no landing cell reaches): the first action, as before descend() existed.
        choice = np.maximum(self.descend(pos, self.home_dist[pos], self.home_dist[self.next_cell[pos]], gains), 0)
        on_pad = self.lands[pos].any(axis=1)
        land = np.argmax(self.lands[pos], axis=1)
        return np.where(on_pad, land, choice).astype(np.int64)

    def descend(self, pos: np.ndarray, here: np.ndarray, after: np.ndarray, gains: np.ndarray | None = None,
                actions: np.ndarray | None = None, allowed: np.ndarray | None = None) -> np.ndarray:
        """(N,) the index into ``actions`` (default: every action) of a move one step down a distance field:
        ``here`` (N,) is the field at ``pos``, ``after`` (N, len(actions)) at each action's next cell. Among the
        non-refused, non-landing moves that lower it, the one with the largest ``gains`` wins, ties to the first
        in order; a row with no such move (the field's source, or a cell it does not reach) gets -1. ``allowed``
        (N, len(actions)), e.g. the task's mask, further restricts the moves."""
        actions = np.arange(self.next_cell.shape[1]) if actions is None else actions
        movable = ~self.refused[pos][:, actions] & ~self.lands[pos][:, actions]
        if allowed is not None:
            movable &= allowed
        closer = (after < np.asarray(here)[:, None]) & movable
        score = closer.astype(np.float64) if gains is None else np.where(closer, 1.0 + gains, 0.0)
        return np.where(closer.any(axis=1), np.argmax(score, axis=1), -1)


def move_tables(gmap: GridMap, actions: tuple[Action, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per (cell, action): the next cell, whether the safety controller refuses it, and whether it lands."""
    h, w = gmap.shape
    rows, cols = gmap.cell_of(np.arange(h * w))
    blocked = gmap.blocked
    next_cell = np.empty((h * w, len(actions)), dtype=np.int64)
    refused = np.zeros((h * w, len(actions)), dtype=bool)
    lands = np.zeros((h * w, len(actions)), dtype=bool)
    landing = gmap.landing.reshape(-1)
    for k, action in enumerate(actions):
        dr, dc = MOVES[action]
        nr, nc = rows + dr, cols + dc
        inside = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
        ok = inside.copy()
        ok[inside] = ~blocked[nr[inside], nc[inside]]
        next_cell[:, k] = np.where(ok, nr * w + nc, rows * w + cols)
        if action == Action.LAND:
            lands[:, k] = landing
            refused[:, k] = ~landing
        elif action != Action.HOVER:
            refused[:, k] = ~ok
    return next_cell, refused, lands
