"""Interquartile mean and stratified-bootstrap confidence intervals over seeds (and tasks).

This follows the definitions of rliable (Agarwal et al., NeurIPS 2021) without depending on it (its
only distribution is an sdist that pulls in arch, pandas and seaborn):

* the interquartile mean (IQM) is the 25% trimmed mean of all runs pooled, as
  ``scipy.stats.trim_mean(scores, 0.25, axis=None)``: ``floor(0.25 n)`` values are cut at each end;
* a stratified bootstrap resamples runs with replacement *within each task* (column) independently,
  so every replicate keeps each task's share of the runs; the interval is the percentile interval of
  the statistic over the replicates.

Scores are ``(runs, tasks)`` matrices; a 1-D array is one task. Replicates come from a seeded
``numpy.random.Generator``, so intervals are reproducible and identical on every rerun of a report.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Statistic = Callable[[np.ndarray], np.ndarray]
"""Maps ``(..., samples)`` to ``(...)``: one value per replicate row."""

DEFAULT_REPS = 50_000
DEFAULT_CONFIDENCE = 0.95
TRIM = 0.25


@dataclass(frozen=True)
class Interval:
    """A point estimate with its confidence interval over ``n`` runs."""

    point: float
    low: float
    high: float
    n: int

    def as_dict(self) -> dict[str, float | int]:
        return {"point": self.point, "low": self.low, "high": self.high, "n": self.n}


def iqm(values: np.ndarray) -> np.ndarray:
    """Interquartile mean along the last axis (scipy's ``trim_mean(x, 0.25)``)."""
    arr = np.sort(np.asarray(values, dtype=np.float64), axis=-1)
    n = arr.shape[-1]
    if n == 0:
        return np.full(arr.shape[:-1], np.nan)
    cut = int(np.floor(TRIM * n))
    return arr[..., cut:n - cut].mean(axis=-1)


def mean(values: np.ndarray) -> np.ndarray:
    """Arithmetic mean along the last axis."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape[-1] == 0:
        return np.full(arr.shape[:-1], np.nan)
    return arr.mean(axis=-1)


def as_score_matrix(scores: np.ndarray | list) -> np.ndarray:
    """``(runs, tasks)`` float matrix; a 1-D input is one task."""
    arr = np.asarray(scores, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"scores must be 1-D (runs) or 2-D (runs, tasks), got shape {arr.shape}")
    if np.isnan(arr).any():
        raise ValueError("scores contain NaN")
    return arr


def stratified_resamples(scores: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """``(reps, runs * tasks)``: each replicate redraws every task's runs with replacement, independently."""
    runs, tasks = scores.shape
    index = rng.integers(0, runs, size=(reps, runs, tasks))
    resampled = np.take_along_axis(scores[None, :, :], index, axis=1)
    return resampled.reshape(reps, runs * tasks)


def bootstrap_interval(scores: np.ndarray | list, statistic: Statistic = iqm, *, reps: int = DEFAULT_REPS,
                       confidence: float = DEFAULT_CONFIDENCE, seed: int = 0) -> Interval:
    """Point estimate of ``statistic`` over all runs pooled, with its stratified-bootstrap percentile CI."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    matrix = as_score_matrix(scores)
    runs = matrix.shape[0]
    if runs == 0:
        return Interval(float("nan"), float("nan"), float("nan"), 0)
    point = float(statistic(matrix.reshape(-1)))
    replicates = statistic(stratified_resamples(matrix, reps, np.random.default_rng(seed)))
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(replicates, [alpha, 1.0 - alpha])
    return Interval(point, float(low), float(high), runs)


def curve_band(curves: np.ndarray, statistic: Statistic = iqm, *, reps: int = 1_000,
               confidence: float = DEFAULT_CONFIDENCE, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per x point of ``(runs, points)`` curves: the statistic over runs and its bootstrap band."""
    arr = np.asarray(curves, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"curves must be (runs, points), got shape {arr.shape}")
    intervals = [bootstrap_interval(arr[:, j], statistic, reps=reps, confidence=confidence, seed=seed + j)
                 for j in range(arr.shape[1])]
    return (np.array([i.point for i in intervals]), np.array([i.low for i in intervals]),
            np.array([i.high for i in intervals]))
