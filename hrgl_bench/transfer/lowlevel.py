"""The waypoint low level: each high-level subgoal of a hierarchical agent flown as one route of straight legs.

Where the route comes from
--------------------------
From the vehicle's cell to the option's subgoal the route follows a collision-free grid path:

* the agent's **own low level** where it reaches the subgoal: the agent is rolled forward on a one-env grid core
  that copies the MuJoCo task's cell, battery, step count and coverage (:class:`GridRollout`), for at most the
  option's horizon k (the flight home: its home distance plus k), exactly as it would act on the grid (the learned
  DDQN's greedy moves, or the BFS descent of ``low_level = "planned"``). The planned low level's walk is itself a
  shortest path, so its first k moves are flown whether or not they reach the subgoal, as the grid option walks
  them (a different shortest path changed what the camera saw and so the high level's next choices: over the
  planned low level on Mahan, 19–37 pp of coverage were lost that way);
* a **shortest path** (:func:`~hrgl_bench.maps.graph.shortest_path`) otherwise, cut to the horizon's k moves as the
  grid option would be (the flight home is never cut: it is a commitment).

The path is shortened into the fewest legs that clear the buildings and flown without stopping at its corners
(:mod:`hrgl_bench.envs.quadrotor.routes`); the camera covers what it sees on the way. One route is one env step of
the task's ``route`` mode, which counts it as one step per cell entered.

Every other policy (the planners, the flat DDQN, an outside method) is flown the same way by
:class:`RolloutRoutePolicy`: its own next moves, as many as a hierarchical option's horizon k, played on the grid
copy, make the route. So ``subgoal`` mode compares every method over the same flight, and a planner's plan is
flown as smoothly as a hierarchy's subgoals.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import Counter

import numpy as np

from hrgl_bench.agents.hierarchy.agent import HierarchicalAgent
from hrgl_bench.agents.hierarchy.config import HierarchyConfig
from hrgl_bench.envs.config import Action
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.quadrotor.config import ActionMode
from hrgl_bench.envs.quadrotor.routes import DEFAULT_MARGIN, ROUTE_POINTS, Clearance, plan_route
from hrgl_bench.maps.graph import map_graph, shortest_path
from hrgl_bench.transfer.terms import TransferError

LEARNED, SHORTEST = "learned", "shortest"
"""Where a route's grid path came from (:attr:`SubgoalRoutePolicy.sources` counts them)."""


class GridRollout:
    """The agent's own low-level route toward its current subgoal, played on a grid copy of a MuJoCo task."""

    def __init__(self, agent: HierarchicalAgent, task):
        self.agent = agent
        self.core = GridCore(task.config, 1, seed=0, gmap=task.map)

    def path(self, task, limit: int, partial: bool = False) -> np.ndarray | None:
        """Flat cells from the task's cell to its option's subgoal as the agent's low level walks them on the grid
        (hovers and refused moves dropped), or None if it does not get there within ``limit`` moves, its option
        changes on the way (a forced return) or the grid episode ends first. With ``partial``, a walk that used up
        its ``limit`` moves short of the subgoal is returned too (the grid option ends there the same way)."""
        core, agent = self.core, self.agent
        self._copy_state(task)
        live = agent.option_state(task)
        ctx = agent.option_state(core)
        goal = int(live.subgoal[0])
        ctx.subgoal[0], ctx.hl_action[0], ctx.returning[0] = goal, live.hl_action[0], live.returning[0]
        ctx.needs_decision[0], ctx.decided[0], ctx.acted[0] = False, True, 0
        cells = [int(core.pos[0])]
        for _ in range(limit):
            actions = agent.act(core.observe(), core, explore=False, expire_options=False)
            if int(ctx.subgoal[0]) != goal or ctx.needs_decision[0]:
                return None
            core.step(actions)
            if int(core.pos[0]) != cells[-1]:
                cells.append(int(core.pos[0]))
            if cells[-1] == goal:
                return np.array(cells, dtype=np.int64)
            if core.done[0]:
                return None
        return np.array(cells, dtype=np.int64) if partial and len(cells) >= 2 else None

    def _copy_state(self, task) -> None:
        core = self.core
        core.reset(observe=False)
        core.pos[0], core.steps[0] = int(task.pos[0]), int(task.steps[0])
        core.battery[0] = int(np.floor(task.battery[0]))
        core.coverage.copy_env(task.coverage)


class _RouteFlyer(ABC):
    """What both route policies share: the task they fly and its legs' clearance, bound by ``begin_episodes``."""

    def __init__(self, margin: float):
        self.margin = margin
        self._task = None
        self._clearance: Clearance | None = None

    def begin_episodes(self, state, envs: np.ndarray) -> None:
        _require_route_task(state)
        if state is not self._task:
            self._task = state
            self._clearance = Clearance.for_map(state.map, state.vehicle_radius, self.margin)
            self._bind(state)
        self._flown().begin_episodes(state, envs)

    def _check_bound(self, state) -> None:
        if state is not self._task:
            raise RuntimeError(f"{type(self).__name__}.begin_episodes was not called for this task")

    @abstractmethod
    def _bind(self, state) -> None:
        """Build what the policy needs per task (its grid copy)."""

    @abstractmethod
    def _flown(self):
        """The grid policy whose decisions are flown."""


class SubgoalRoutePolicy(_RouteFlyer):
    """A :class:`~hrgl_bench.agents.hierarchy.agent.HierarchicalAgent` whose subgoals the waypoint low level flies.

    The high level decides as on the grid, once per route: every route ends its option (at the subgoal, or after
    the horizon's k moves), so the next action is a new decision. "Return and land" is a commitment, as on the
    grid: its route flies to the landing cell, and once there the vehicle descends to land (the ``route`` mode's
    landing: a leg end at height 0, touching down on the pad).

    Drives a one-env :class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask` in ``route`` mode.
    """

    def __init__(self, agent, horizon: int | None = None, margin: float = DEFAULT_MARGIN):
        if not isinstance(agent, HierarchicalAgent):
            raise TransferError(f"subgoal mode needs a hierarchical agent (hrl, achmp, hrgl), got "
                                f"{type(agent).__name__}")
        super().__init__(margin)
        self.agent = agent
        self.name = f"{agent.name}-subgoal"
        self.horizon = int(horizon if horizon is not None else agent.config.subgoal_horizon)
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        self.sources: Counter[str] = Counter()
        self._rollout: GridRollout | None = None

    def _bind(self, state) -> None:
        self._rollout = GridRollout(self.agent, state)

    def _flown(self):
        return self.agent

    def act(self, obs: dict[str, np.ndarray], state, explore: bool = False) -> np.ndarray:
        self._check_bound(state)
        context = self.agent.option_state(state)
        # Every route ended its option: the agent decides again (evaluation never calls its observe(), where it
        # would ask for a decision itself); it then decides in act(), exactly as on the grid.
        if not context.returning[0]:
            context.needs_decision[0] = True
        self.agent.act(obs, state, explore=explore, expire_options=False)  # its low-level action is not used
        pos, subgoal, returning = int(state.pos[0]), int(context.subgoal[0]), bool(context.returning[0])
        x, y, _ = state.estimated_position().tolist()
        if pos == subgoal:
            return _hold_action(state, pos, land=returning)
        path = self._path(state, pos, subgoal, returning)
        if path is None:
            return _hold_action(state, pos, land=False)
        route = plan_route(path, self._clearance, start_xy=(x, y))
        return route.action(state.quad.altitude)[None]

    def _path(self, state, pos: int, subgoal: int, returning: bool) -> np.ndarray | None:
        """The grid path of the next route (see the module docstring); None when the subgoal cannot be reached."""
        home = int(state.masker.home_dist[pos]) if returning else 0
        # A planned low level's walk is itself a shortest path (BFS descent): its first k moves are the grid
        # option's, reached or not. A learned one is trusted only where it gets there.
        partial = self.agent.config.low_level == "planned" and not returning
        learned = self._rollout.path(state, home + self.horizon, partial=partial)
        if learned is not None and len(learned) >= 2:
            self.sources[LEARNED] += 1
            return learned
        graph = map_graph(state.map)
        if not graph.passable.reshape(-1)[pos]:
            return None
        try:
            path = shortest_path(graph, pos, subgoal)
        except ValueError:
            return None
        self.sources[SHORTEST] += 1
        return path if returning else path[:self.horizon + 1]


ROLLOUT_HORIZON = HierarchyConfig().subgoal_horizon
"""Moves per route of :class:`RolloutRoutePolicy`: a hierarchical option's default horizon k."""


class RolloutRoutePolicy(_RouteFlyer):
    """Any grid policy flown as routes: its next moves, played on a one-env grid copy of the MuJoCo task.

    At each decision the copy takes the task's cell, steps, coverage and budget (the return rule's, so the policy
    turns home on the energy actually spent, as it does in ``discrete`` mode); the policy then acts on the copy
    for up to ``horizon`` moves, exactly as it would on the grid, and the cells it enters are flown as one route.
    A LAND it chooses ends the route there, and the next decision descends onto the pad. The policy's own state
    (a planner's goal, its sweep position, its homing flag) advances with the moves it chose, which the route then
    flies. Drives a one-env :class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask` in ``route`` mode.
    """

    def __init__(self, policy, horizon: int = ROLLOUT_HORIZON, margin: float = DEFAULT_MARGIN):
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        super().__init__(margin)
        self.policy, self.horizon = policy, int(horizon)
        self.name = f"{getattr(policy, 'name', type(policy).__name__)}-subgoal"
        self._core: GridCore | None = None

    def _bind(self, state) -> None:
        self._core = GridCore(state.config, 1, seed=0, gmap=state.map)

    def _flown(self):
        return self.policy

    def act(self, obs: dict[str, np.ndarray], state, explore: bool = False) -> np.ndarray:
        self._check_bound(state)
        cells, land = self._rollout(state, explore)
        if len(cells) == 1:
            return _hold_action(state, cells[0], land=land)
        x, y, _ = state.estimated_position().tolist()
        # The policy's moves are its coverage plan: every turn is kept (shortening would skip its detours).
        route = plan_route(np.array(cells, dtype=np.int64), self._clearance, start_xy=(x, y), follow=True)
        return route.action(state.quad.altitude)[None]

    def _rollout(self, state, explore: bool) -> tuple[list[int], bool]:
        """The cells the policy enters on the grid copy (its cell first) and whether it then chose to land."""
        core = self._core
        core.reset(observe=False)
        core.pos[0], core.steps[0] = int(state.pos[0]), int(state.steps[0])
        # The copy's budget is min(battery, max_steps - steps): the task's own budget, whole moves.
        core.battery[0] = int(np.floor(state.budget()[0]))
        core.coverage.copy_env(state.coverage)
        cells = [int(core.pos[0])]
        for _ in range(self.horizon):
            action = self.policy.act(core.observe(), core, explore=explore)
            if int(action[0]) == Action.LAND and core.map.landing.reshape(-1)[cells[-1]]:
                return cells, True
            result = core.step(action)
            if int(core.pos[0]) != cells[-1]:
                cells.append(int(core.pos[0]))
            if core.done[0] or result.refused[0]:
                break
        return cells, False


def _hold_action(task, cell: int, *, land: bool) -> np.ndarray:
    """A one-point route to ``cell``'s centre: at the nominal altitude, or down to the ground to land."""
    x, y = task.frame.cell_to_xy(*task.map.cell_of(cell))
    z = 0.0 if land else task.quad.altitude
    return np.tile(np.array([x, y, z, 0.0]), (ROUTE_POINTS, 1))[None]


def _require_route_task(state) -> None:
    if getattr(state, "mode", None) is not ActionMode.ROUTE or state.num_envs != 1:
        raise TransferError("subgoal mode flies routes: it drives a one-env QuadrotorCoverageTask with "
                            "action_mode='route'")
