"""Benchmarks, one module per ``hrgl-bench bench`` target: env and training throughput (:mod:`.env`,
:mod:`.train`), the SB3 adapter against the core (:mod:`.sb3`), the quadrotor's physics rate (:mod:`.quadrotor`),
MuJoCo rendering (:mod:`.render`), MCAP logging (:mod:`.mcap`), big-map loading (:mod:`.map`) and generation
(:mod:`.generated`) and the invariant soak (:mod:`.soak`); :mod:`.timing` is their shared timing loop.

The machines these run on are shared and noisy: each reports a reference or a floor measured in the same run.
"""
