"""The visit tracker: counts and first-visit steps, whether steps come one at a time or as a
whole rollout."""

from __future__ import annotations

import numpy as np

from explab.training.exploration import VisitTracker


def test_first_visits_and_counts_by_hand():
    vt = VisitTracker(np.ones((4, 3), dtype=bool))
    vt.record(np.array([[1, 2], [1, 2], [0, 0]]), 8)
    vt.record(np.array([[1, 2], [3, 1]]), 16)
    assert vt.first_visit[1, 2] == 8 and vt.first_visit[0, 0] == 8 and vt.first_visit[3, 1] == 16
    assert vt.counts[1, 2] == 3 and vt.counts[3, 1] == 1 and vt.counts.sum() == 5
    assert (vt.first_visit >= 0).sum() == 3
    assert vt.coverage == 3 / 12


def test_a_rollout_in_one_call_equals_step_by_step():
    rng = np.random.default_rng(0)
    one, many = VisitTracker(np.ones((7, 5), dtype=bool)), VisitTracker(np.ones((7, 5), dtype=bool))
    one.record(np.array([[2, 2]]), 0)
    many.record(np.array([[2, 2]]), 0)
    positions, steps = [], []
    for t in range(1, 40):
        pos = np.stack([rng.integers(7, size=4), rng.integers(5, size=4)], 1)
        one.record(pos, 4 * t)
        positions.append(pos)
        steps.append(np.full(4, 4 * t))
    # Shuffled, so that the earliest step of a cell is not simply its first row.
    order = rng.permutation(len(np.concatenate(steps)))
    many.record(np.concatenate(positions)[order], np.concatenate(steps)[order])
    np.testing.assert_array_equal(one.counts, many.counts)
    np.testing.assert_array_equal(one.first_visit, many.first_visit)
    assert 0 < (one.first_visit > 0).sum() < 35
