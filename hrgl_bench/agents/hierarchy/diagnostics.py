"""What each hierarchical mechanism is doing, measured while the agent acts: the numbers a reader needs to tell a
weak method from a weak implementation (issue 21).

Two kinds of figures, each with one home:

* :class:`DecisionTally`, kept per batched core beside its option bookkeeping (so the training core's figures
  and an evaluation core's never mix): the chosen subgoals' BFS distance, how long options last and how often
  the low level arrives, by the distance band of the subgoal it was given, and HRGL's dynamic goal (its block's
  uncovered-target density and BFS distance) and landmark plan (path hops).
* :class:`LossWindow`, kept by the agent: the high level's L_TD, L_adj and L_lm averaged over the updates since
  it was last read (a learning-curve point reads it, so each point shows the losses of the stretch before it).

ψ's balanced accuracy against BFS <= k is computed on demand by the agent
(:func:`~hrgl_bench.agents.hierarchy.adjacency.adjacency_accuracy`). Every key is present in every summary, NaN
where nothing was measured yet, so a learning curve has the same columns at every point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DISTANCE_BANDS: tuple[tuple[int, int], ...] = ((1, 5), (6, 10), (11, 20), (21, 10**9))
"""Subgoal distance bands (BFS steps from the UAV's cell at the decision, inclusive) of the low level's arrival
rate. With the default k = 10 an option lasts at most 10 steps, so a subgoal beyond 10 steps cannot be reached in
one option: the last two bands show how often the high level asks for that."""

DIAG_PREFIX = "diag_"
"""The diagnostics' key prefix in curves and summaries (kept apart from the task metrics)."""


def band_key(band: tuple[int, int], what: str = "arrival") -> str:
    """The summary key of a distance band: ``what`` is "arrival" (the rate) or "share" (of all options)."""
    low, high = band
    return f"{DIAG_PREFIX}{what}_d{low}_{high}" if high < 10**9 else f"{DIAG_PREFIX}{what}_d{low}_plus"


def band_title(band: tuple[int, int]) -> str:
    low, high = band
    return f"{low}–{high}" if high < 10**9 else f"> {low - 1}"


def _mean(total: float, count: float) -> float:
    return float(total / count) if count else float("nan")


@dataclass
class DecisionTally:
    """Running sums over one core's decisions and options (see the module docstring)."""

    decisions: int = 0
    subgoal_distance: float = 0.0
    options: int = 0
    option_length: float = 0.0
    arrivals: int = 0
    band_options: np.ndarray = field(default_factory=lambda: np.zeros(len(DISTANCE_BANDS), dtype=np.int64))
    band_arrivals: np.ndarray = field(default_factory=lambda: np.zeros(len(DISTANCE_BANDS), dtype=np.int64))
    goals: int = 0
    goal_density: float = 0.0
    goal_distance: float = 0.0
    plans: int = 0
    landmark_hops: float = 0.0

    def record_decisions(self, distances: np.ndarray) -> None:
        """BFS distances from the UAVs' cells to the subgoals just chosen (return-and-land excluded)."""
        self.decisions += int(distances.size)
        self.subgoal_distance += float(np.sum(distances))

    def record_options(self, lengths: np.ndarray, arrived: np.ndarray, distances: np.ndarray) -> None:
        """Subgoal options that just ended: their low-level steps, whether the UAV stands on the subgoal, and the
        subgoal's BFS distance when it was chosen."""
        self.options += int(lengths.size)
        self.option_length += float(np.sum(lengths))
        self.arrivals += int(np.count_nonzero(arrived))
        for b, (low, high) in enumerate(DISTANCE_BANDS):
            inside = (distances >= low) & (distances <= high)
            self.band_options[b] += int(np.count_nonzero(inside))
            self.band_arrivals[b] += int(np.count_nonzero(inside & arrived))

    def record_goal(self, density: float, distance: float) -> None:
        """HRGL's dynamic goal at one decision: its block's uncovered-target density and its BFS distance."""
        self.goals += 1
        self.goal_density += float(density)
        self.goal_distance += float(distance)

    def record_plan(self, hops: int) -> None:
        """HRGL's landmark plan at one decision: edges from the UAV to the dynamic goal."""
        self.plans += 1
        self.landmark_hops += float(hops)

    def summary(self) -> dict[str, float]:
        out = {f"{DIAG_PREFIX}subgoal_distance": _mean(self.subgoal_distance, self.decisions),
               f"{DIAG_PREFIX}option_length": _mean(self.option_length, self.options),
               f"{DIAG_PREFIX}arrival": _mean(self.arrivals, self.options)}
        for b, band in enumerate(DISTANCE_BANDS):
            out[band_key(band)] = _mean(self.band_arrivals[b], self.band_options[b])
            out[band_key(band, "share")] = _mean(self.band_options[b], self.options)
        return out

    def landmark_summary(self) -> dict[str, float]:
        return {f"{DIAG_PREFIX}goal_density": _mean(self.goal_density, self.goals),
                f"{DIAG_PREFIX}goal_distance": _mean(self.goal_distance, self.goals),
                f"{DIAG_PREFIX}landmark_hops": _mean(self.landmark_hops, self.plans)}


LOSS_KEYS = ("loss_td", "loss_adj", "loss_lm")


class LossWindow:
    """The high level's losses averaged over its updates since the window was last read."""

    def __init__(self, keys: tuple[str, ...]):
        self.keys = keys
        self._sums = dict.fromkeys(keys, 0.0)
        self._counts = dict.fromkeys(keys, 0)

    def add(self, metrics: dict[str, float]) -> None:
        """One :meth:`~hrgl_bench.agents.dqn.learner.DoubleDQN.maybe_update` result (losses averaged over its
        ``updates`` updates), weighted by that count."""
        weight = int(metrics.get("updates", 1))
        for key in self.keys:
            if key in metrics:
                self._sums[key] += metrics[key] * weight
                self._counts[key] += weight

    def read(self) -> dict[str, float]:
        """The window's means (NaN for a loss with no update in it), and a new window."""
        out = {f"{DIAG_PREFIX}{k}": _mean(self._sums[k], self._counts[k]) for k in self.keys}
        self._sums = dict.fromkeys(self.keys, 0.0)
        self._counts = dict.fromkeys(self.keys, 0)
        return out
