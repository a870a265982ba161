"""The policies a transfer flies: a job's agent from its checkpoint (or a classical reference), run unchanged in
discrete mode, or a hierarchical agent whose high-level subgoals are flown directly as waypoints (subgoal mode)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hrgl_bench.agents.hierarchy.agent import HierarchicalAgent
from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.agents.registry import HIERARCHICAL, LEARNED
from hrgl_bench.envs.config import TaskConfig
from hrgl_bench.envs.quadrotor.config import ActionMode
from hrgl_bench.experiment.job import load_agent
from hrgl_bench.transfer.jobs import TransferError


def waypoint_action(task, cell: int, *, land: bool = False) -> np.ndarray:
    """The ``waypoint`` action (1, 3) that flies ``task``'s vehicle toward the centre of flat ``cell`` by at most
    the env's reach, at the nominal altitude; with ``land`` it also descends to the ground (the env ends the
    episode at touchdown: landed on a landing cell, a crash elsewhere).

    Offsets are taken from the navigation estimate (:meth:`QuadrotorCoverageTask.estimated_position`), as the env
    applies them.
    """
    quad = task.quad
    reach = quad.waypoint_reach * float(task.map.cell_size)
    row, col = divmod(int(cell), task.map.shape[1])
    cx, cy = task.frame.cell_to_xy(row, col)
    x, y, z = task.estimated_position().tolist()
    dx, dy = cx - x, cy - y
    distance = math.hypot(dx, dy)
    # Keep the direction and bound the length by the reach: a long leg is flown as several reach-long actions.
    scale = 1.0 if distance <= reach else reach / distance
    ax, ay = dx * scale / reach, dy * scale / reach
    # A full -1 aims a climb-length below the vehicle, which the env clamps to the ground.
    az = -1.0 if land else min(max((quad.altitude - z) / quad.climb, -1.0), 1.0)
    return np.array([[ax, ay, az]], dtype=np.float64)


class SubgoalWaypointPolicy:
    """A :class:`~hrgl_bench.agents.hierarchy.agent.HierarchicalAgent` whose subgoals are flown directly as waypoints.

    The high level decides as on the grid: at the first action, when the vehicle's cell is the subgoal, or after
    ``horizon`` actions (default the agent's k); "return and land" is a commitment, as on the grid. Each action
    flies toward the subgoal cell's centre by at most the env's ``waypoint_reach`` (straight, at the nominal
    altitude: there is no low level to steer around buildings, so a straight leg through one is a collision);
    under "return and land" it flies to the landing cell and, once in it, descends to land.

    Landing: ``waypoint`` mode has no LAND action. A waypoint's height is clamped to ``[0, ceiling]``, and a target
    at height 0 descends until touchdown, which ends the episode as a landing on a landing cell (no faster than
    ``landing_speed``; the position loop slows the descent near its target, so it touches down at a fraction of a
    metre per second) and as a ground-contact crash anywhere else. Unlike the discrete LAND, the camera stays on
    during the descent; its footprint only shrinks, so it sees nothing new.

    Drives a one-env :class:`~hrgl_bench.envs.quadrotor.env.QuadrotorCoverageTask` in ``waypoint`` mode.
    """

    def __init__(self, agent, horizon: int | None = None):
        if not isinstance(agent, HierarchicalAgent):
            raise TransferError(f"subgoal mode needs a hierarchical agent (hrl, achmp, hrgl), got "
                                f"{type(agent).__name__}")
        self.agent = agent
        self.name = f"{agent.name}-subgoal"
        self.horizon = int(horizon if horizon is not None else agent.config.subgoal_horizon)
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        self._since_decision = 0

    def begin_episodes(self, state, envs: np.ndarray) -> None:
        self.agent.begin_episodes(state, envs)
        self._since_decision = 0

    def act(self, obs: dict[str, np.ndarray], state, explore: bool = False) -> np.ndarray:
        _require_waypoint_task(state)
        # The agent's per-task option state (its public option_state): evaluation never calls its observe(), which
        # is where it would ask for a new decision, so this wrapper asks (the agent then decides in act(), exactly
        # as on the grid).
        context = self.agent.option_state(state)
        pos = int(state.pos[0])
        if not context.returning[0] and (pos == int(context.subgoal[0]) or self._since_decision >= self.horizon):
            context.needs_decision[0] = True
        if context.needs_decision[0]:
            self._since_decision = 0
        self.agent.act(obs, state, explore=explore, expire_options=False)  # its low-level action is not used
        self._since_decision += 1
        subgoal = int(context.subgoal[0])
        return waypoint_action(state, subgoal, land=bool(context.returning[0]) and pos == subgoal)


def _require_waypoint_task(state) -> None:
    if getattr(state, "mode", None) is not ActionMode.WAYPOINT or state.num_envs != 1:
        raise TransferError("subgoal mode flies waypoints: it drives a one-env QuadrotorCoverageTask with "
                            "action_mode='waypoint'")


def build_policy(base: str, seed: int, task: TaskConfig, checkpoint: Path | None, mode: str,
                 method: str | None = None):
    """The policy of a job for ``mode``: a learned agent from its checkpoint, or a classical reference."""
    if mode == "subgoal" and base not in HIERARCHICAL:
        raise TransferError(f"subgoal mode needs a hierarchical method ({', '.join(HIERARCHICAL)}); "
                            f"'{method or base}' is {base}")
    if base not in LEARNED:
        return make_reference_policy(base, seed=seed)
    if checkpoint is None:
        raise TransferError(f"method '{method or base}' learns: it needs a checkpoint")
    agent, payload = load_agent(Path(checkpoint), task)
    if payload["base"] != base:
        raise TransferError(f"{checkpoint}: a checkpoint of a {payload['base']} agent "
                            f"('{payload['method']}'), not of {base}")
    return SubgoalWaypointPolicy(agent) if mode == "subgoal" else agent


def _agent_of(policy) -> HierarchicalAgent | None:
    inner = policy.agent if isinstance(policy, SubgoalWaypointPolicy) else policy
    return inner if isinstance(inner, HierarchicalAgent) else None


def plan_cells(policy, task) -> tuple[tuple[int, int] | None, list[tuple[int, int]]]:
    """The current subgoal cell and landmark cells of a hierarchical policy (none for other policies)."""
    agent = _agent_of(policy)
    if agent is None:
        return None, []
    width = task.map.shape[1]
    subgoal = divmod(int(agent.current_subgoals(task)[0]), width)
    landmarks = [divmod(int(c), width) for c in agent.current_landmarks(task, 0)]
    return subgoal, landmarks
