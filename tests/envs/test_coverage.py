"""CoverageTracker's queries for learned agents: uncovered targets per cell set and per pooled block."""

from __future__ import annotations

import numpy as np

from hrgl_bench.envs.coverage import CoverageTracker, PaddedLayout


def _tracker() -> CoverageTracker:
    # A 4x4 map pooled in 2x2 blocks; env 0 has targets in the top-left block only, env 1 everywhere.
    layout = PaddedLayout(4, 4, 1)
    tracker = CoverageTracker(layout, 2, 2, ())
    targets = np.zeros((2, 4, 4), dtype=bool)
    targets[0, :2, :2] = True
    targets[1] = True
    tracker.reset(np.arange(2), targets)
    return tracker


def test_blocks_with_uncovered_targets_follow_what_was_covered():
    tracker = _tracker()
    top_left, bottom_right = 0, 15  # flat cells
    np.testing.assert_array_equal(tracker.block_has_uncovered(np.array([bottom_right, bottom_right])), [False, True])
    np.testing.assert_array_equal(tracker.block_has_uncovered(np.array([top_left, top_left])), [True, True])
    block = tracker.layout.flat_to_padded(np.array([0, 1, 4, 5]))
    tracker.apply_view(np.stack([block, np.full(4, tracker.layout.padding_cell)]), np.zeros(2, dtype=np.int64))
    np.testing.assert_array_equal(tracker.block_has_uncovered(np.array([top_left, top_left])), [False, True])
    assert not tracker.uncovered_blocks(0).any()
    expected = np.ones((4, 4), dtype=bool)
    np.testing.assert_array_equal(tracker.uncovered_blocks(1), expected.reshape(-1))


def test_count_uncovered_sums_over_the_last_axis_per_env():
    tracker = _tracker()
    cells = tracker.layout.flat_to_padded(np.array([[[0, 1, 15], [15, 14, 13]], [[0, 1, 15], [15, 14, 13]]]))
    np.testing.assert_array_equal(tracker.count_uncovered(np.array([0, 1]), cells), [[2, 0], [3, 3]])
    np.testing.assert_array_equal(tracker.count_uncovered(np.array([1]), cells[:1]), [[3, 3]])
