"""The interquartile mean and the stratified bootstrap against known cases and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from hrgl_bench.analysis.stats import bootstrap_interval, curve_band, iqm, mean, stratified_resamples


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 10, 33])
def test_iqm_is_scipys_25_percent_trimmed_mean(n):
    values = np.random.default_rng(n).normal(size=n)
    assert iqm(values) == pytest.approx(sps.trim_mean(values, 0.25))


def test_iqm_known_values():
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # cuts 1, 2 and 7, 8
    assert iqm(np.array([0.0, 0.0, 0.0, 100.0])) == pytest.approx(0.0)  # one outlier trimmed
    assert iqm(np.array([3.0, 5.0])) == pytest.approx(4.0)  # too few to trim: the mean
    assert np.isnan(iqm(np.array([])))


def test_iqm_of_a_matrix_pools_all_runs_like_rliable():
    scores = np.random.default_rng(0).uniform(size=(6, 3))
    interval = bootstrap_interval(scores, iqm, reps=10)
    assert interval.point == pytest.approx(sps.trim_mean(scores, 0.25, axis=None))


def test_constant_scores_give_a_degenerate_interval():
    interval = bootstrap_interval([0.7, 0.7, 0.7], iqm, reps=500)
    assert (interval.point, interval.low, interval.high) == pytest.approx((0.7, 0.7, 0.7))


def test_one_run_gives_its_value():
    interval = bootstrap_interval([0.42], iqm, reps=100)
    assert (interval.point, interval.low, interval.high, interval.n) == pytest.approx((0.42, 0.42, 0.42, 1))


def test_seeded_intervals_are_reproducible_and_seed_dependent():
    values = np.random.default_rng(1).normal(size=12)
    a = bootstrap_interval(values, iqm, reps=300, seed=3)
    b = bootstrap_interval(values, iqm, reps=300, seed=3)
    c = bootstrap_interval(values, iqm, reps=300, seed=4)
    assert a == b
    assert (a.low, a.high) != (c.low, c.high)


def test_stratification_keeps_each_tasks_share():
    # Task A scores 0 in every run, task B scores 1: a stratified replicate always holds as many runs of
    # each, so the mean is exactly 0.5 in every replicate; pooled resampling would scatter it.
    scores = np.column_stack([np.zeros(5), np.ones(5)])
    interval = bootstrap_interval(scores, mean, reps=2000, seed=0)
    assert (interval.point, interval.low, interval.high) == pytest.approx((0.5, 0.5, 0.5))
    resamples = stratified_resamples(scores, 50, np.random.default_rng(0))
    assert resamples.shape == (50, 10)
    assert np.all(resamples.sum(axis=1) == 5)


def test_resamples_draw_only_from_their_own_task():
    scores = np.column_stack([np.arange(4.0), 10 + np.arange(4.0)])
    resampled = stratified_resamples(scores, 200, np.random.default_rng(1)).reshape(200, 4, 2)
    assert set(np.unique(resampled[:, :, 0])) <= set(scores[:, 0])
    assert set(np.unique(resampled[:, :, 1])) <= set(scores[:, 1])


def test_percentile_interval_matches_scipy_bootstrap():
    values = np.random.default_rng(7).normal(loc=2.0, scale=1.5, size=40)
    ours = bootstrap_interval(values, mean, reps=20_000, seed=0)
    theirs = sps.bootstrap((values,), np.mean, n_resamples=20_000, method="percentile", confidence_level=0.95,
                           random_state=np.random.default_rng(0)).confidence_interval
    # Two independent Monte Carlo estimates of the same percentiles: a few hundredths of a sd apart.
    assert ours.low == pytest.approx(theirs.low, abs=0.05)
    assert ours.high == pytest.approx(theirs.high, abs=0.05)


def test_interval_covers_the_true_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(11)
    trials, hits = 300, 0
    for t in range(trials):
        sample = rng.normal(loc=1.0, size=30)
        interval = bootstrap_interval(sample, mean, reps=400, seed=t)
        hits += interval.low <= 1.0 <= interval.high
    # Percentile bootstrap at n = 30 is a little liberal; 300 trials have a binomial sd of about 1.3 points.
    assert 0.88 <= hits / trials <= 0.99


def test_iqm_interval_brackets_the_point_and_narrows_with_more_runs():
    rng = np.random.default_rng(5)
    small = bootstrap_interval(rng.normal(size=8), iqm, reps=2000)
    large = bootstrap_interval(rng.normal(size=200), iqm, reps=2000)
    assert small.low <= small.point <= small.high
    assert (large.high - large.low) < (small.high - small.low)


def test_curve_band_is_per_point():
    curves = np.array([[0.0, 0.5, 1.0], [0.0, 0.7, 1.0], [0.0, 0.6, 1.0]])
    centre, low, high = curve_band(curves, iqm, reps=200)
    assert centre == pytest.approx([0.0, 0.6, 1.0])
    assert low[0] == high[0] == 0.0 and low[2] == high[2] == 1.0
    assert low[1] < 0.6 < high[1]


@pytest.mark.parametrize("bad", [np.zeros((2, 2, 2)), [np.nan, 1.0]])
def test_bad_scores_raise(bad):
    with pytest.raises(ValueError):
        bootstrap_interval(bad)


def test_bad_confidence_raises():
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_interval([1.0, 2.0], confidence=1.5)
