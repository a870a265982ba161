"""Classical reference planners for the coverage task: a greedy frontier planner and a boustrophedon sweep.

Neither learns. Both read the full map and the batched task state (position, battery, uncovered targets,
config), as a practitioner's planner with a map would, and both are deterministic: ``explore`` is ignored.

Shortest paths
--------------
Each planner flies towards one target cell at a time (a goal, a waypoint, the nearest landing cell) down
that cell's BFS distance field over the 4-connected free cells (:func:`~hrgl_bench.maps.graph.bfs_distances`),
so every flight is a shortest path. Where several next cells are equally short, it takes the one whose camera sees the
most uncovered targets right now (then the first of N, E, S, W). With arbitrary tie-breaks instead (the
order in which the graph stores neighbours), two storage orders moved mean coverage by up to 8 points on
a shipped map (industrial: 0.918 against 0.842); this rule ties the choice to the task rather than to
the storage. Following a field also needs no stored path, so a refused or perturbed move never
invalidates a plan.

A field is searched only when the target cell changes: a greedy re-plan searches from the UAV (to score
candidate goals) and from the chosen goal; the sweep's fixed waypoints and the landing zone are searched
once per map. Measured on random 20 %-obstacle maps, one search takes about
0.05 ms at 32x32, 0.13 ms at 64x64 and 0.3 ms at 100x100. An all-pairs table instead costs about 1.2 s
and 32 MiB (as uint16) at 64x64, and 8 s and 190 MiB at 100x100. A greedy re-plan also has to count the
uncovered targets every reachable cell sees (about 0.12 ms at 64x64), so a table could at best halve a
re-plan while adding seconds per map and failing to scale: searching per decision wins.

Return rule
-----------
The budget is the task's (:meth:`GridState.budget`): the battery, or the steps left before ``max_steps``
truncates the episode where that is fewer (a truncated episode never lands); in the MuJoCo task also the moves the
energy left affords at the energy per metre and per second measured so far, with a reserve.
``reserve(c) = home_dist(c) + 1 + safety_margin``: the moves to
the nearest landing cell, the LAND action and a margin. A planner moves to cell ``n`` only while
``budget - 1 >= reserve(n)``; otherwise it flies home for the rest of the episode and lands. Every step
home lowers ``home_dist`` by one, so ``budget >= reserve(pos)`` holds at every step and the UAV always
lands. This is the ``return`` action-mask rule of :mod:`hrgl_bench.envs.masks` with the margin, computed by
the same :class:`~hrgl_bench.envs.masks.ActionMasker`. Because neighbouring cells' home distances differ by
at most one, a UAV sent home by its budget
lands with ``safety_margin`` or ``safety_margin + 1`` units left. An episode that starts with less than
``1 + safety_margin`` lands at once.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from hrgl_bench.agents.base import GridState, Policy, RandomPolicy
from hrgl_bench.agents.registry import REFERENCE_POLICIES
from hrgl_bench.envs.config import MOVES, Action
from hrgl_bench.envs.grid.core import sensor_cells
from hrgl_bench.envs.masks import ActionMasker
from hrgl_bench.maps.graph import UNREACHABLE, GridGraph, bfs_distances, map_graph, reachable_cells
from hrgl_bench.maps.gridmap import GridMap, cell_of
from hrgl_bench.maps.visibility import cached_visibility, footprint_offsets

COMPASS = (Action.NORTH, Action.EAST, Action.SOUTH, Action.WEST)
"""Move order of the neighbour table, and so the final tie-break between equally good next cells."""


# --- map tables shared by both planners -------------------------------------------------------------------

def neighbour_table(blocked: np.ndarray) -> np.ndarray:
    """``(H*W, 4)`` int64: the free cell one move away in each :data:`COMPASS` direction, -1 if none."""
    h, w = blocked.shape
    rows, cols = cell_of(np.arange(h * w), w)
    table = np.full((h * w, len(COMPASS)), -1, dtype=np.int64)
    for k, action in enumerate(COMPASS):
        dr, dc = MOVES[action]
        nr, nc = rows + dr, cols + dc
        ok = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
        ok[ok] = ~blocked[nr[ok], nc[ok]]
        table[ok, k] = nr[ok] * w + nc[ok]
    return table


@dataclass(frozen=True, eq=False)
class PlannerTables:
    """What both planners precompute once per (map, config, coverage layout)."""

    width: int
    graph: GridGraph
    neighbours: np.ndarray
    """(H*W, 4) free neighbour in each :data:`COMPASS` direction, -1 if none."""
    returns: ActionMasker
    """The task's return rule (:mod:`hrgl_bench.envs.masks`) with the planner's safety margin."""
    landing: np.ndarray
    """(H*W,) bool landing cells."""
    sensor: np.ndarray
    """(H*W, F) padded indices each cell's camera sees (the padding cell where it sees nothing)."""
    move_action: dict[tuple[int, int], int]
    """(drow, dcol) -> index of that move in ``config.actions``."""
    land_action: int


def build_tables(state: GridState, safety_margin: int) -> PlannerTables:
    gmap, config = state.map, state.config
    graph = map_graph(gmap)
    index = {action: k for k, action in enumerate(config.actions)}
    return PlannerTables(
        width=gmap.shape[1], graph=graph, neighbours=neighbour_table(gmap.blocked),
        returns=ActionMasker.for_map(gmap, config.actions, "return", safety_margin),
        landing=gmap.landing.reshape(-1),
        sensor=sensor_cells(gmap, config, state.coverage), move_action={MOVES[a]: index[a] for a in COMPASS},
        land_action=index[Action.LAND],
    )


# --- the shared batched driver ------------------------------------------------------------------------------

class _ReferencePlanner(ABC):
    """The tables, the return rule, field following and the act loop; subclasses choose where to fly."""

    name = "reference"

    def __init__(self, safety_margin: int = 1):
        if safety_margin < 0:
            raise ValueError(f"safety_margin must be >= 0, got {safety_margin}")
        self.safety_margin = safety_margin
        self.searches = 0
        """BFS searches run so far (the planner's dominant cost)."""
        self._map: GridMap | None = None
        self._key: tuple | None = None
        self.tables: PlannerTables | None = None
        self._allocate(0)

    def begin_episodes(self, state: GridState, envs: np.ndarray) -> None:
        self._prepare(state)
        for env in np.asarray(envs, dtype=np.int64).reshape(-1).tolist():
            self._homing[env] = False
            self._begin_env(env, int(state.pos[env]))

    def _prepare(self, state: GridState) -> None:
        key = (state.config, state.coverage.layout, state.num_envs)
        if state.map is not self._map or key != self._key:
            self._map, self._key = state.map, key
            self.tables = build_tables(state, self.safety_margin)
            self._build_map_plan(state)
            self._allocate(state.num_envs)

    def _allocate(self, num_envs: int) -> None:
        # Envs never begun (the runner leaves envs with no episodes to play) just hold at home.
        self._homing = np.ones(num_envs, dtype=bool)
        self._allocate_plans(num_envs)

    def _search(self, source: int) -> np.ndarray:
        self.searches += 1
        return bfs_distances(self.tables.graph, source)

    def act(self, obs: dict[str, np.ndarray], state: GridState, explore: bool = False) -> np.ndarray:
        if state.map is not self._map or state.num_envs != len(self._homing):
            raise RuntimeError(f"{type(self).__name__}.begin_episodes was not called for this state")
        uncovered = state.coverage.uncovered
        budget = self._budget(state)
        actions = np.empty(state.num_envs, dtype=np.int64)
        for env, (pos, actions_left) in enumerate(zip(state.pos.tolist(), budget.tolist(), strict=True)):
            actions[env] = self._act_one(env, pos, actions_left, uncovered[env])
        return actions

    def _budget(self, state: GridState) -> np.ndarray:
        """Actions each env may still take: the task's return-rule budget (:meth:`GridState.budget`): on the grid
        its battery, or fewer where ``max_steps`` truncates sooner (a truncated episode never lands); in MuJoCo
        also what the energy actually spent leaves."""
        return state.budget()

    def _act_one(self, env: int, pos: int, budget: int, uncovered: np.ndarray) -> int:
        if not self._homing[env] and budget > 0:
            nxt = self._next_cell(env, pos, budget, uncovered)
            if nxt is not None and budget - 1 >= self._reserve(nxt):
                return self._move_action(pos, nxt)
            self._homing[env] = True
        return self._home_action(pos, uncovered)

    def _reserve(self, cell: int) -> int:
        return int(self.tables.returns.reserve(cell))

    def _move_action(self, pos: int, nxt: int) -> int:
        (r0, c0), (r1, c1) = cell_of(pos, self.tables.width), cell_of(nxt, self.tables.width)
        return self.tables.move_action[(r1 - r0, c1 - c0)]

    def _home_action(self, pos: int, uncovered: np.ndarray) -> int:
        if self.tables.landing[pos]:
            return self.tables.land_action
        nxt = self._step_down(pos, self.tables.returns.home_dist, uncovered)
        # Cut off from every landing cell (a start never is): landing where it stands is all that is left.
        return self.tables.land_action if nxt is None else self._move_action(pos, nxt)

    def _step_down(self, pos: int, field: np.ndarray, uncovered: np.ndarray) -> int | None:
        """The neighbour one step closer to the field's source that sees the most uncovered targets."""
        here = int(field[pos])
        if here == UNREACHABLE or here == 0:
            return None
        nbrs = self.tables.neighbours[pos]
        nbrs = nbrs[nbrs >= 0]
        nbrs = nbrs[field[nbrs] == here - 1]
        if len(nbrs) == 1:
            return int(nbrs[0])
        gains = uncovered[self.tables.sensor[nbrs]].sum(axis=1)
        return int(nbrs[int(np.argmax(gains))])

    @abstractmethod
    def _build_map_plan(self, state: GridState) -> None:
        """Precompute what the planner needs per map beyond ``self.tables``."""

    @abstractmethod
    def _allocate_plans(self, num_envs: int) -> None:
        """Allocate the planner's own per-env state."""

    @abstractmethod
    def _begin_env(self, env: int, start: int) -> None:
        """Reset the planner's own per-env state for a new episode starting at cell ``start``."""

    @abstractmethod
    def _next_cell(self, env: int, pos: int, budget: int, uncovered: np.ndarray) -> int | None:
        """The neighbouring cell to fly to, or None to head home."""


# --- greedy frontier ----------------------------------------------------------------------------------------

def best_goal(dist: np.ndarray, gain: np.ndarray, cells: np.ndarray, budget: int, reserve: np.ndarray
              ) -> int | None:
    """The cell with the most uncovered targets in view per step of travel that the action budget affords.

    ``dist``, ``gain`` and ``reserve`` are aligned with ``cells``. The score is ``gain / (dist + 1)``: the
    extra step in the denominator damps the pull of one-step neighbours that see a few stragglers against a
    rich region a few steps further (``gain / dist`` and ``gain / (dist + 2)`` scored within a few points
    of it, either way, on random maps). A goal is affordable when ``budget - dist >= reserve`` at it,
    which makes every step of a shortest path to it affordable too. Ties go to the lowest cell index.
    """
    ok = (dist >= 1) & (gain > 0) & (budget - dist >= reserve)
    if not ok.any():
        return None
    score = np.where(ok, gain / (dist + 1.0), -1.0)
    return int(cells[int(np.argmax(score))])


class GreedyFrontierPlanner(_ReferencePlanner):
    """Fly to the affordable cell that sees the most uncovered targets per step of travel; repeat.

    A goal is kept until the UAV reaches it or some of the targets it would see get covered on the way;
    then the planner searches again from the UAV's cell. Re-planning at every step instead scored no
    better on random maps and costs a search per step. When no affordable cell sees an uncovered target,
    the UAV goes home and lands.
    """

    name = "greedy"

    def _build_map_plan(self, state: GridState) -> None:
        # Goals come from the live coverage at each re-plan; the shared tables are all it needs per map.
        return None

    def _allocate_plans(self, num_envs: int) -> None:
        self._goal = np.full(num_envs, -1, dtype=np.int64)
        self._goal_gain = np.zeros(num_envs, dtype=np.int64)
        self._goal_field: list[np.ndarray | None] = [None] * num_envs

    def _begin_env(self, env: int, start: int) -> None:
        self._goal[env] = -1
        self._goal_field[env] = None

    def _gain_at(self, cell: int, uncovered: np.ndarray) -> int:
        return int(np.count_nonzero(uncovered[self.tables.sensor[cell]]))

    def _next_cell(self, env: int, pos: int, budget: int, uncovered: np.ndarray) -> int | None:
        goal = int(self._goal[env])
        stale = goal < 0 or goal == pos or self._gain_at(goal, uncovered) != self._goal_gain[env]
        if stale and not self._replan(env, pos, budget, uncovered):
            return None
        return self._step_down(pos, self._goal_field[env], uncovered)

    def _replan(self, env: int, pos: int, budget: int, uncovered: np.ndarray) -> bool:
        """Choose a new goal for env and search its field; False when no affordable cell is worth a visit."""
        tables = self.tables
        # Cells further than this cannot be visited with the budget to land afterwards.
        limit = budget - 1 - self.safety_margin
        self._goal[env] = -1
        if limit < 1:
            return False
        dist = self._search(pos)
        cells = np.flatnonzero(dist <= limit)
        gain = uncovered[tables.sensor[cells]].sum(axis=1)
        reserve = tables.returns.reserve(cells)
        goal = best_goal(dist[cells], gain, cells, budget, reserve)
        if goal is None:
            return False
        self._goal[env] = goal
        self._goal_gain[env] = self._gain_at(goal, uncovered)
        self._goal_field[env] = self._search(goal)
        return True


# --- boustrophedon sweep -----------------------------------------------------------------------------------

def _tile_viewpoints(gmap: GridMap, half_size: int, rows: range, cols: range, limit: int | None
                     ) -> list[tuple[int, np.ndarray]]:
    """Up to ``limit`` (None: no limit) reachable viewpoints that together see the tile's visible free
    cells, each with its duty: the flat indices of the tile cells it was picked to see.

    Candidates are the reachable cells whose footprint can overlap the tile. Viewpoints are picked greedily
    (a set cover): each time the candidate that sees the most tile cells not yet seen, preferring cells
    inside the tile (to keep the sweep on its lane), then the cell nearest the tile's centre (Manhattan),
    then the lowest index. An unobstructed tile gets its centre alone; a tile with a building in it gets the
    best free cell beside the building or, without a limit, the few around it that together see the rest;
    a tile nobody can see into gets none.
    """
    h, w = gmap.shape
    r0, r1 = max(rows.start - half_size, 0), min(rows.stop + half_size, h)
    c0, c1 = max(cols.start - half_size, 0), min(cols.stop + half_size, w)
    cand_r, cand_c = np.nonzero(reachable_cells(gmap)[r0:r1, c0:c1])
    cand_r, cand_c = cand_r + r0, cand_c + c0
    cand = cand_r * w + cand_c
    offsets = footprint_offsets(half_size)
    seen_r = cand_r[:, None] + offsets[None, :, 0]
    seen_c = cand_c[:, None] + offsets[None, :, 1]
    in_tile = (seen_r >= rows.start) & (seen_r < rows.stop) & (seen_c >= cols.start) & (seen_c < cols.stop)
    which, k = np.nonzero(cached_visibility(gmap, half_size)[cand] & in_tile)
    sees = np.zeros((len(cand), len(rows) * len(cols)), dtype=bool)
    sees[which, (seen_r[which, k] - rows.start) * len(cols) + seen_c[which, k] - cols.start] = True
    inside = (cand_r >= rows.start) & (cand_r < rows.stop) & (cand_c >= cols.start) & (cand_c < cols.stop)
    centre_r, centre_c = (rows.start + rows.stop - 1) / 2, (cols.start + cols.stop - 1) / 2
    off_centre = np.abs(cand_r - centre_r) + np.abs(cand_c - centre_c)
    tile_r, tile_c = np.divmod(np.arange(len(rows) * len(cols)), len(cols))
    tile_cells = (tile_r + rows.start) * w + tile_c + cols.start
    unseen = sees.any(axis=0)
    chosen: list[tuple[int, np.ndarray]] = []
    while unseen.any() and (limit is None or len(chosen) < limit):
        new = (sees & unseen).sum(axis=1)
        best = np.lexsort((cand, off_centre, -new, ~(inside & (new > 0))))[0]
        chosen.append((int(cand[best]), tile_cells[sees[best] & unseen]))
        unseen &= ~sees[best]
    return chosen


def tile_viewpoints(gmap: GridMap, half_size: int, limit: int | None = 1) -> list[list[list[tuple[int, np.ndarray]]]]:
    """Viewpoints and duties of every (2r+1)-square tile of a partition of the map, ``[tile_row][tile_col]``.

    Tiles as wide as the footprint make the footprints of neighbouring tile centres tile the map exactly:
    lanes are ``2r + 1`` cells apart. The last row and column of tiles may be narrower.
    """
    side = 2 * half_size + 1
    h, w = gmap.shape
    row_bands = [range(r, min(r + side, h)) for r in range(0, h, side)]
    col_bands = [range(c, min(c + side, w)) for c in range(0, w, side)]
    return [[_tile_viewpoints(gmap, half_size, rows, cols, limit) for cols in col_bands] for rows in row_bands]


def sweep_lanes(viewpoints: list[list[list[tuple[int, np.ndarray]]]], width: int, axis: str) -> list[list[int]]:
    """Non-empty lanes of waypoints, each in increasing order along it: a tile row's viewpoints sorted by
    column for ``"rows"`` (east-west sweeps), a tile column's sorted by row for ``"cols"`` (north-south)."""
    bands = viewpoints if axis == "rows" else [list(band) for band in zip(*viewpoints, strict=True)]

    def along_then_across(cell: int) -> tuple[int, int]:
        row, col = cell_of(cell, width)
        return (col, row) if axis == "rows" else (row, col)

    lanes = [sorted((cell for tile in band for cell, _ in tile), key=along_then_across) for band in bands]
    return [lane for lane in lanes if lane]


def _straight_and_free(a: int, b: int, blocked: np.ndarray, axis: str) -> bool:
    w = blocked.shape[1]
    (ra, ca), (rb, cb) = cell_of(a, w), cell_of(b, w)
    if axis == "rows":
        return ra == rb and not blocked[ra, min(ca, cb):max(ca, cb) + 1].any()
    return ca == cb and not blocked[min(ra, rb):max(ra, rb) + 1, ca].any()


def count_turns(lanes: list[list[int]], blocked: np.ndarray, axis: str) -> int:
    """90-degree turns of a serpentine over ``lanes``: two per U-turn between lanes, two per jog inside a
    lane where consecutive waypoints are not joined by a straight free segment along it."""
    turns = 2 * (len(lanes) - 1)
    for lane in lanes:
        turns += 2 * sum(not _straight_and_free(a, b, blocked, axis) for a, b in zip(lane, lane[1:], strict=False))
    return turns


def serpentine(lanes: list[list[int]], reverse_lanes: bool, flip_first: bool) -> np.ndarray:
    """The waypoints lane by lane, alternating direction, in one of the four corner-to-corner variants."""
    order = lanes[::-1] if reverse_lanes else lanes
    cells: list[int] = []
    for k, lane in enumerate(order):
        cells.extend(lane if (k % 2 == 0) != flip_first else lane[::-1])
    return np.array(cells, dtype=np.int64)


@dataclass(frozen=True)
class SweepPlan:
    """The map's lawnmower: the sweep axis, its lanes, the four serpentine variants over them, and each
    waypoint's duty (the flat indices of the tile cells it is visited to see)."""

    axis: str
    lanes: list[list[int]]
    turns: int
    variants: tuple[np.ndarray, ...]
    duty: dict[int, np.ndarray]


def plan_sweep(gmap: GridMap, half_size: int, viewpoints_per_tile: int | None = 1) -> SweepPlan:
    """Sweep along the axis whose serpentine has fewer turns (rows on a tie)."""
    viewpoints = tile_viewpoints(gmap, half_size, viewpoints_per_tile)
    duty: dict[int, list[np.ndarray]] = {}
    for band in viewpoints:
        for tile in band:
            for cell, cells in tile:
                # A cell can be a viewpoint of two neighbouring tiles; one visit serves both duties.
                duty.setdefault(cell, []).append(cells)
    merged = {cell: np.concatenate(parts) for cell, parts in duty.items()}
    best: SweepPlan | None = None
    for axis in ("rows", "cols"):
        lanes = sweep_lanes(viewpoints, gmap.shape[1], axis)
        turns = count_turns(lanes, gmap.blocked, axis)
        if best is None or turns < best.turns:
            variants = tuple(serpentine(lanes, rev, flip) for rev in (False, True) for flip in (False, True))
            best = SweepPlan(axis, lanes, turns, variants, merged)
    return best


class BoustrophedonPlanner(_ReferencePlanner):
    """A lawnmower sweep over the footprint tiles, with shortest-path detours between waypoints.

    Each episode takes the serpentine variant whose first waypoint is nearest the start. A waypoint whose
    footprint duty (the cells of its tile it was picked to see; the whole footprint for an unobstructed
    tile's centre) holds no uncovered target is skipped: there is nothing left for it to see, whether that
    was covered on the way, by an earlier lane, or never held a target. Judging by the duty rather than
    everything in view keeps a viewpoint beside a building from being visited for targets that its own
    tile's other viewpoints or the next lane will see anyway. After the last waypoint, or when the battery
    calls for it, the UAV goes home and lands.
    """

    name = "boustrophedon"

    def __init__(self, safety_margin: int = 1, viewpoints_per_tile: int | None = 1):
        """``viewpoints_per_tile``: 1 is the classic lawnmower (one waypoint per tile); ``None`` adds as many
        viewpoints as it takes to see every visible cell of a tile with a building in it. On the shipped
        maps, the extra viewpoints gained a few coverage points where the battery allows a full sweep
        (urban, industrial) and lost up to 20 on mahan, where it does not and they lengthen the tour by half.
        """
        if viewpoints_per_tile is not None and viewpoints_per_tile < 1:
            raise ValueError(f"viewpoints_per_tile must be >= 1 or None, got {viewpoints_per_tile}")
        self.viewpoints_per_tile = viewpoints_per_tile
        super().__init__(safety_margin)

    def _build_map_plan(self, state: GridState) -> None:
        self.sweep = plan_sweep(state.map, state.config.sensor_half_size, self.viewpoints_per_tile)
        layout = state.coverage.layout
        self._duty = {cell: layout.flat_to_padded(cells) for cell, cells in self.sweep.duty.items()}
        # Waypoints are fixed per map, so each one's distance field is searched at most once per map.
        self._fields: dict[int, np.ndarray] = {}

    def _allocate_plans(self, num_envs: int) -> None:
        self._order: list[np.ndarray] = [np.empty(0, dtype=np.int64) for _ in range(num_envs)]
        self._index = np.zeros(num_envs, dtype=np.int64)

    def _field(self, waypoint: int) -> np.ndarray:
        if waypoint not in self._fields:
            self._fields[waypoint] = self._search(waypoint)
        return self._fields[waypoint]

    def _begin_env(self, env: int, start: int) -> None:
        firsts = [int(self._field(int(v[0]))[start]) if len(v) else UNREACHABLE for v in self.sweep.variants]
        self._order[env] = self.sweep.variants[int(np.argmin(firsts))]
        self._index[env] = 0

    def _current_waypoint(self, env: int, pos: int, uncovered: np.ndarray) -> int | None:
        order, duty = self._order[env], self._duty
        k = int(self._index[env])
        while k < len(order) and (order[k] == pos or not uncovered[duty[int(order[k])]].any()):
            k += 1
        self._index[env] = k
        return int(order[k]) if k < len(order) else None

    def _next_cell(self, env: int, pos: int, budget: int, uncovered: np.ndarray) -> int | None:
        while (waypoint := self._current_waypoint(env, pos, uncovered)) is not None:
            field = self._field(waypoint)
            if field[pos] != UNREACHABLE:
                return self._step_down(pos, field, uncovered)
            # Reachable only from another landing zone's component, not from here.
            self._index[env] += 1
        return None


PLANNERS = {cls.name: cls for cls in (GreedyFrontierPlanner, BoustrophedonPlanner)}
"""The classical planners by their registry name (:mod:`hrgl_bench.agents.registry`)."""


def make_reference_policy(name: str, seed: int = 0) -> Policy:
    """A policy that needs no training: a classical planner (deterministic) or the random floor."""
    key = name.lower()
    if key == RandomPolicy.name:
        return RandomPolicy(seed)
    if key not in PLANNERS or key not in REFERENCE_POLICIES:
        raise ValueError(f"unknown reference policy '{name}' (valid: {', '.join(REFERENCE_POLICIES)})")
    return PLANNERS[key]()
