"""A scripted method to copy: walk to the nearest uncovered target, and let the action mask bring you home.

Run it beside the built-in methods (from the checkout)::

    .venv/bin/hrgl-bench run --suite urban --profile smoke --method examples/nearest_target.py:NearestTarget

It reads the full task state, as the classical references do (``state.map``, ``state.coverage``, ``state.pos``),
and never learns, so its job only scores it on the suite's final episodes. It relies on the suite's action mask
(``action_mask = "return"``, every shipped suite's): a move is allowed only while a landing cell stays
reachable, so picking allowed actions is enough to get home; it lands when nothing else is allowed. The protocol
is documented in ``hrgl_bench/agents/external.py``.
"""

from __future__ import annotations

import numpy as np

from hrgl_bench.envs.config import MOVES, Action
from hrgl_bench.maps.graph import UNREACHABLE, bfs_distances, map_graph

MOVE_ACTIONS = (Action.NORTH, Action.EAST, Action.SOUTH, Action.WEST)


class NearestTarget:
    """Scripted example: down the BFS distance to the nearest uncovered target; lands when the mask says so."""

    name = "nearest-target"
    label = "Nearest target (example)"

    def __init__(self, context):
        # Ties between equally short moves go to a random one: a fixed order can walk back and forth forever.
        self.rng = np.random.default_rng(context.seed)

    def begin_episodes(self, state, envs: np.ndarray) -> None:
        return None  # it keeps no per-episode memory

    def act(self, obs: dict[str, np.ndarray], state, explore: bool = False) -> np.ndarray:
        allowed = state.action_masks()
        return np.array([self._one(state, env, allowed[env]) for env in range(state.num_envs)], dtype=np.int64)

    def _one(self, state, env: int, allowed: np.ndarray) -> int:
        pos = int(state.pos[env])
        dist = self._distances(state, env)
        moves = [(int(dist[self._next(state, pos, a)]), int(a)) for a in MOVE_ACTIONS if allowed[a]]
        if dist[pos] == UNREACHABLE or not moves:
            # Nothing left to fly to, or no move allowed: land if it may, else wait.
            for action in (Action.LAND, Action.HOVER):
                if allowed[action]:
                    return int(action)
            return int(np.flatnonzero(allowed)[0])
        best = min(d for d, _ in moves)
        return int(self.rng.choice([a for d, a in moves if d == best]))

    def _distances(self, state, env: int) -> np.ndarray:
        """Moves from every cell to the nearest uncovered target cell (a target on a building: its free neighbours);
        to the nearest landing cell once none is left."""
        gmap = state.map
        passable = map_graph(gmap).passable
        uncovered = state.coverage.uncovered_map(env)
        sources = uncovered & passable
        blocked_targets = uncovered & ~passable
        if blocked_targets.any():
            near = np.zeros_like(blocked_targets)
            near[1:] |= blocked_targets[:-1]
            near[:-1] |= blocked_targets[1:]
            near[:, 1:] |= blocked_targets[:, :-1]
            near[:, :-1] |= blocked_targets[:, 1:]
            sources |= near & passable
        if not sources.any():
            sources = gmap.landing & passable
        return bfs_distances(map_graph(gmap), np.flatnonzero(sources))

    @staticmethod
    def _next(state, pos: int, action: Action) -> int:
        """The cell a move leads to (the mask has already refused moves off the map or into obstacles)."""
        height, width = state.map.shape
        row, col = divmod(pos, width)
        dr, dc = MOVES[action]
        r, c = row + dr, col + dc
        return r * width + c if 0 <= r < height and 0 <= c < width else pos
