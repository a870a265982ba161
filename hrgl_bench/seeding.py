"""Every random stream of a benchmark job, derived from its seed by ``numpy.random.SeedSequence`` spawn keys.

A job with seed ``s`` draws each stream from ``SeedSequence(s, spawn_key=(PURPOSE,))``; a batched core spawns
one child per env from it. So:

* streams of one seed never overlap (different spawn keys), and neither do streams of different seeds
  (different entropy): seed 0's training envs share nothing with seed 1's, where ``seed + i`` per env
  made seeds 0 and 1 share all but one env stream;
* the final-evaluation episodes of a seed are the same for every method (paired comparisons), because
  they depend on the seed and the purpose alone.

The purposes are fixed integers: changing one changes every result, so they are pinned by a test.
"""

from __future__ import annotations

import numpy as np

PURPOSES: dict[str, int] = {
    "train-envs": 1,
    "curve-eval": 2,
    "final-eval": 3,
    "high": 11,
    "low": 12,
    "rnd": 13,
    "adjacency": 14,
    "prefill": 15,
    "flat": 16,
    "reference": 17,
    "pretrain": 18,
}
EVAL_SEED_BASE = 50_000
"""The seed of the episodes a saved agent plays after its run (``hrgl-bench eval``; the transfer study plays job
seed S with seed EVAL_SEED_BASE + S): a plain integer seed, far above the small seeds of the runs' jobs."""


def stream(seed: int, purpose: str) -> np.random.SeedSequence:
    """The SeedSequence of ``purpose`` for a job seeded ``seed``."""
    if purpose not in PURPOSES:
        raise ValueError(f"unknown random stream {purpose!r} (known: {', '.join(PURPOSES)})")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.SeedSequence(int(seed), spawn_key=(PURPOSES[purpose],))


def derived_seed(seed: int, purpose: str) -> int:
    """A 63-bit integer seed for components that take an int (torch generators, configs)."""
    return int(stream(seed, purpose).generate_state(1, np.uint64)[0] >> np.uint64(1))
