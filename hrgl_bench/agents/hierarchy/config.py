"""The hierarchical methods' hyper-parameters: :class:`HierarchyConfig` and HRGL's :class:`LandmarkConfig`.

Which variant a config builds (HRL, ACHMP or HRGL) and what each adds is the method registry's
(:mod:`hrgl_bench.agents.registry`); this module only reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from hrgl_bench.agents.dqn.learner import DQNConfig
from hrgl_bench.agents.hierarchy.adjacency import AdjacencyConfig
from hrgl_bench.agents.registry import BASELINE_HIERARCHY, HIERARCHICAL, METHODS
from hrgl_bench.typed import check_fields

LEVEL_DEFAULTS: dict[str, dict[str, Any]] = {
    "high": {"hidden_sizes": (256, 256), "learning_starts": 200, "train_every": 2},
    "low": {"hidden_sizes": (256, 256), "lr": 3e-4},
}
"""Each level's own DQN settings. They sit above a suite's shared ``[learner]`` table (the suite changes a
level's own setting in ``[hierarchy.high]`` / ``[hierarchy.low]``), so the shared table cannot silently
replace them."""


@dataclass(frozen=True)
class LandmarkConfig:
    """HRGL's landmark guidance (paper section 4)."""

    coverage_landmarks: int = 20
    """Landmarks drawn by farthest point sampling over visited cells (HIGL: 20)."""
    target_landmarks: int = 10
    """Landmarks taken from the top of the RND novelty queue."""
    queue_size: int = 50
    """Capacity of the run's target-landmark priority queue (one for the whole run, as in HIGL)."""
    use_coverage: bool = True
    """Ablation switch (paper Fig. 11): without coverage landmarks."""
    use_target: bool = True
    """Ablation switch (paper Fig. 11): without target landmarks."""
    space: Literal["psi", "xy"] = "psi"
    """Space in which coverage landmarks are spread out."""
    goal_strategy: Literal["largest", "nearest"] = "largest"
    """Which uncovered component's centroid is the dynamic goal."""
    pseudo_step: float = 2.0
    """Pseudo-landmark step delta from the UAV toward the first landmark, in global blocks (x g cells)."""
    cut_threshold: float = 3.0
    """Planning-graph edges longer than this psi-distance are cut (each node keeps its best edge)."""
    refresh_every: int = 2_000
    """Env steps between recomputing the coverage landmarks."""
    loss_space: Literal["psi", "cell"] = "psi"
    """The landmark loss's distance: psi-space hinge, or squared distance in cell space."""
    rnd_lr: float = 1e-3
    """Learning rate of the RND predictor."""
    rnd_update_every: int = 8
    """Env steps whose visited cells are pooled into one RND predictor update (one Adam step per env step
    cost about as much as the rest of HRGL's bookkeeping together)."""

    def __post_init__(self) -> None:
        check_fields(self)
        counts = {"coverage_landmarks": self.coverage_landmarks, "target_landmarks": self.target_landmarks,
                  "queue_size": self.queue_size, "refresh_every": self.refresh_every,
                  "rnd_update_every": self.rnd_update_every}
        bad = [f"{k} must be >= {0 if 'landmarks' in k else 1}, got {v}" for k, v in counts.items()
               if v < (0 if "landmarks" in k else 1)]
        if self.pseudo_step <= 0 or self.cut_threshold <= 0 or self.rnd_lr <= 0:
            bad.append("pseudo_step, cut_threshold and rnd_lr must be > 0")
        if bad:
            raise ValueError("invalid LandmarkConfig: " + "; ".join(bad))


@dataclass(frozen=True)
class HierarchyConfig:
    """One hierarchical method's hyper-parameters; the suite sets the shared ones once for all methods."""

    method: str = BASELINE_HIERARCHY
    """A hierarchical method of the registry (:data:`~hrgl_bench.agents.registry.HIERARCHICAL`): 'hrl' (the
    baseline, the default), 'achmp' (adds the adjacency loss) or 'hrgl' (adds landmarks and the landmark loss)."""
    subgoal_horizon: int = 10
    """k: low-level steps per high-level decision at most."""
    arrival_bonus: float = 1.0
    """Intrinsic reward for reaching the subgoal."""
    hindsight: bool = True
    """Also store each option's low-level transitions relabelled with the cell it actually ended in. On urban
    this lifted the low level's arrival rate at 12.8k env steps from 49% to 84% (random subgoals, k = 25)."""
    high: DQNConfig = field(default_factory=lambda: DQNConfig(**LEVEL_DEFAULTS["high"]))
    low: DQNConfig = field(default_factory=lambda: DQNConfig(**LEVEL_DEFAULTS["low"]))
    random_subgoal_steps: int = 0
    """Prefill: for this many env steps of training the high level picks uniformly among the subgoals it may
    pick (its transitions still train it), so its replay starts with options spread over the map."""
    random_subgoal_reach: bool = False
    """Draw the random subgoals of the prefill and of the low level's pretraining among those within k BFS steps
    of the UAV (all where none is). On Mahan 93% of uniformly drawn subgoals lie beyond k = 10, and the low level
    pretrained on them oscillated short of subgoals 3-5 steps away (issue 21, finding 9)."""
    voluntary_return: bool = True
    """Whether the high level may choose return-and-land while a subgoal still fits the battery. Under the
    task's ``return`` mask rule an option ends with the flight home whenever the budget demands it, so
    choosing to land early can only lose coverage; False removes that choice (it stays the only action
    when no subgoal fits)."""
    pretrain_low_steps: int = 0
    """Start the low level from a goal-reaching low level pretrained for this many env steps on random
    subgoals, shared by every hierarchical method and seed of a suite run (:mod:`hrgl_bench.agents.hierarchy.pretrain`);
    0 trains it from scratch in every job."""
    intra_option: bool = False
    """Also store, when a subgoal option ends by arrival or at k, an SMDP transition from every intermediate state
    of it: (s_t, g, sum_i gamma^(i-t) r_i, gamma^(L-t), s_L), each a valid start of the same option (issue 21,
    finding 7: one transition per option gave about 12-15k high-level transitions in 150k env steps). They are not
    new experience, so the high level's update schedule does not count them; return-and-land options, which run
    to the episode's end, add none."""
    option_limit: Literal["k", "reach"] = "k"
    """When a subgoal option that has not arrived ends. 'k': after ``subgoal_horizon`` steps, the paper's fixed
    decision frequency. 'reach': after max(k, 2 d) steps, d the subgoal's BFS distance when it was chosen, so a
    subgoal beyond k can still be reached (on Mahan 61-78% of the chosen subgoals lie beyond k = 10, and those
    options all timed out short of them: issue 21, finding 9). Hindsight and intra-option transitions still
    keep an option's first k steps."""
    low_level: Literal["learned", "planned"] = "learned"
    """Who flies a subgoal option. 'learned': the paper's goal-conditioned DDQN on the local map. 'planned': a
    step down the subgoal's BFS distance field (a shortest path; among equally short moves the one whose camera
    sees the most uncovered targets, as the flight home does), with no low-level network trained or pretrained.
    It reaches every subgoal in exactly its BFS distance when that fits the horizon, so its row separates what
    the high level chooses from how well the low level flies (issue 17's grid setting; issue 21, finding 9)."""
    scripted_return: bool = True
    """Fly return-and-land down the map's home-distance field (the shortest path, as the planners do)
    instead of by the learned low level."""
    adjacency: AdjacencyConfig = field(default_factory=AdjacencyConfig)
    lambda_adj: float = 1.0
    """Weight of the adjacency loss (ACHMP, HRGL); 0 turns it off (the paper's Fig. 10 sweep)."""
    adjacency_mode: Literal["soft", "hard"] = "soft"
    """'soft' adds L_adj to the TD loss; 'hard' masks non-adjacent subgoals when acting (ablation)."""
    lambda_lm: float = 1.0
    """Weight of the landmark loss (HRGL)."""
    loss_form: Literal["q", "selection"] = "selection"
    """Where the soft adjacency and landmark hinges act. 'q' (every table before 2026-12-18, now an ablation):
    ``L_adj`` and ``L_lm`` under ``pi = softmax(Q/T)`` are added to the high level's TD loss, so the hinge's
    gradient raises the Q of near subgoals and those raised values enter the Double-DQN target (on Mahan over
    the planned low level it kept ACHMP local: 18.9% coverage against 29.2% for 'selection', separated; see the
    README). 'selection' (the default): Q stays a pure TD estimate, and the penalty
    ``lambda_adj h_adj + lambda_lm h_lm`` is subtracted from Q where the high level picks a subgoal and in the
    target's argmax (the adjacency term there: the pseudo-landmark of s' is not known). The policy
    ``softmax((Q - lambda h) / T)`` is the Boltzmann actor that maximises ``E_pi[Q] - lambda E_pi[h] + T H(pi)``:
    HRAC's actor objective with an entropy term, solved exactly instead of by gradient steps on an actor."""
    landmarks: LandmarkConfig = field(default_factory=LandmarkConfig)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in HIERARCHICAL:
            raise ValueError(f"unknown hierarchical method '{self.method}' (valid: {', '.join(HIERARCHICAL)})")
        check_fields(self)
        if self.subgoal_horizon < 1:
            raise ValueError(f"subgoal_horizon must be >= 1, got {self.subgoal_horizon}")
        if self.lambda_adj < 0 or self.lambda_lm < 0:
            raise ValueError("lambda_adj and lambda_lm must be >= 0")
        if self.pretrain_low_steps < 0:
            raise ValueError(f"pretrain_low_steps must be >= 0, got {self.pretrain_low_steps}")
        if self.random_subgoal_steps < 0:
            raise ValueError(f"random_subgoal_steps must be >= 0, got {self.random_subgoal_steps}")
        if self.loss_form == "selection" and self.landmarks.loss_space != "psi":
            raise ValueError("loss_form = 'selection' measures the landmark hinge in psi-space: set "
                             "landmarks.loss_space = 'psi'")

    @property
    def selection_penalty(self) -> bool:
        """Whether the soft hinges act on the high level's choice rather than on its Q (``loss_form``)."""
        return self.loss_form == "selection" and self.adjacency_mode == "soft" and self.uses_adjacency

    @property
    def uses_adjacency(self) -> bool:
        return METHODS[self.method].adjacency

    @property
    def uses_landmarks(self) -> bool:
        return METHODS[self.method].landmarks
