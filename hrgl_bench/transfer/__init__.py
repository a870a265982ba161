"""Grid-to-continuous transfer: the grid-trained agents of a run flown by the MuJoCo quadrotor, with robustness
variants, per-suite tables, and rollout videos and MCAP logs of one agent.

Protocol
--------
Every complete job of a suite in a run directory (``OUT/<suite>/<method>/seed<S>/``) is evaluated on its own
evaluation task (``eval_task``, else ``task``, from its ``config.json``):

* **grid**: ``episodes`` greedy episodes on a one-env :class:`~hrgl_bench.envs.grid.core.GridCore`;
* **MuJoCo**: the same episodes (same seed, so the same starts, batteries and targets: the quadrotor task draws
  exactly as the grid core's env 0) on a :class:`~hrgl_bench.envs.quadrotor.env.QuadrotorCoverageTask` on the same
  TaskConfig, in one or both modes:

  - ``discrete``: the agent runs unchanged; its discrete actions become the waypoints the controller flies (the
    env's discrete action mode);
  - ``subgoal``: the waypoint low level flies routes of straight legs round the buildings (the env's ``route``
    action mode). A hierarchical agent's high level picks grid subgoals as on the grid, and each is flown along the
    agent's own low-level path where it reaches the subgoal and a shortest path otherwise
    (:class:`~hrgl_bench.transfer.lowlevel.SubgoalRoutePolicy`); any other policy's next k moves, played on a grid
    copy, are flown as one route (:class:`~hrgl_bench.transfer.lowlevel.RolloutRoutePolicy`).

  Learned agents are rebuilt from ``checkpoint.pt``; classical references (which have none) are built directly and
  flown too, as references.

Episodes of job seed ``S`` use seed ``EVAL_SEED_BASE + S``, the runner's final-evaluation seed. Per job the episode
metrics are averaged; the tables give, per method, the interquartile mean over seeds with its 95% stratified-bootstrap
confidence interval, the statistic of the runner's suite tables (:mod:`hrgl_bench.analysis.stats`). The transfer gap
is paired: per seed, MuJoCo coverage minus grid coverage of the same episodes, in percentage points.

Robustness: the MuJoCo evaluation is repeated under each variant of
:data:`~hrgl_bench.envs.quadrotor.disturbances.VARIANTS` (wind gusts, mass +20%, thrust -15%, position noise), in
the first chosen mode, and the table gives each variant's coverage and its paired change from the nominal flight.

What can differ in discrete mode: each grid move is flown to the next cell's centre and the camera's footprint
matches the grid's, so undisturbed flights visit the grid's cells and see the grid's targets. The battery is
counted in grid action units from the flown energy (a hover costs about 0.92 of a move, a landing 0.7), so a
policy that watches its battery may act differently, and a move that times out (gusts, model errors) costs more.
The return rule's budget is priced on the energy the flight has actually spent (see
:mod:`hrgl_bench.envs.quadrotor.energy`), so a disturbed flight turns home sooner than the grid's.

Output: Markdown printed, and under ``OUT/transfer/``: ``<suite>_transfer.{md,csv}``, ``<suite>_robustness.{md,csv}``,
``episodes.csv`` (every episode) and ``transfer.json`` (everything, with the settings); videos in ``OUT/videos/``.

Modules
-------
``jobs`` (the run directory's complete jobs), ``policy`` (the policies flown, from checkpoints), ``lowlevel`` (the
waypoint low level of subgoal mode),
``evaluate`` (the episodes on the grid and in MuJoCo, in worker processes), ``tables`` (aggregation, Markdown,
CSV and JSON), ``render`` (rollout videos and MCAP logs), ``run`` (the transfer evaluation end to end) and ``cli``
(the ``transfer`` and ``render`` commands and ``run``'s transfer switches).
"""
