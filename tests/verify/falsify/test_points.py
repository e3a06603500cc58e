"""lyapcert.verify.falsify.points: the spread-out choice of starts (greedy, best first)."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from lyapcert.verify.falsify.points import spread_top


@settings(deadline=None)
@example(count=10, k=3, min_dist=0.0, seed=0)  # no spacing asked: distinct rows all the same
@given(count=st.integers(0, 300), k=st.integers(0, 12), min_dist=st.floats(0, 0.5), seed=st.integers(0, 2**32 - 1))
def test_spread_top_is_the_greedy_best_first_choice(count, k, min_dist, seed):
    """Chosen rows: best first, finite scores, distinct, no two closer than min_dist; and every
    row not chosen that scores above the last chosen is within min_dist of a better chosen one."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(size=(count, 2))
    s = rng.normal(size=count)
    s[rng.uniform(size=count) < 0.1] = np.nan
    idx = spread_top(X, s, k, min_dist)
    if k == 0:
        assert idx.size == 0
        return
    assert idx.size <= k and len(set(idx.tolist())) == idx.size and np.all(np.isfinite(s[idx]))
    assert np.all(np.diff(s[idx]) <= 0)
    for a in range(idx.size):
        for b in range(a):
            assert np.linalg.norm(X[idx[a]] - X[idx[b]]) >= min_dist
    last = s[idx[-1]] if idx.size == k and k else -np.inf
    for i in np.flatnonzero(np.isfinite(s) & (s > last)):
        if i not in idx:
            better = idx[s[idx] >= s[i]]
            assert np.min(np.linalg.norm(X[better] - X[i], axis=1)) < min_dist
