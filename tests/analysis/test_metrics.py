"""Reproduction metrics (lyapcert.analysis.metrics): SEA, DTW, V_rmse, final distance."""

from __future__ import annotations

import numpy as np
import pytest
import similaritymeasures
from hypothesis import given
from hypothesis import strategies as st

from lyapcert.analysis.metrics import dtw_distance, final_distance, swept_error_area, velocity_rmse
from lyapcert.errors import DimensionError


curves = st.integers(5, 40).flatmap(lambda n: st.tuples(st.just(n), st.integers(0, 10_000)))


@given(curves, st.integers(5, 40))
def test_dtw_matches_similaritymeasures(nc, m):
    n, seed = nc
    rng = np.random.default_rng(seed)
    a, b = np.cumsum(rng.normal(size=(n, 2)), 0), np.cumsum(rng.normal(size=(m, 2)), 0)
    expected, _ = similaritymeasures.dtw(a, b)
    assert dtw_distance(a, b) == pytest.approx(expected, rel=1e-12)


def test_dtw_hand_cases():
    a = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert dtw_distance(a, a) == 0.0
    assert dtw_distance(a, a + [0.0, 1.0]) == pytest.approx(3.0)
    assert dtw_distance(a, np.array([[0.0, 0.0], [2.0, 0.0]])) == pytest.approx(1.0)


def test_sea_hand_cases_and_independent_area():
    x = np.linspace(0, 2, 21)
    d = np.stack([x, np.zeros_like(x)], 1)
    r = np.stack([x, 0.5 * np.ones_like(x)], 1)
    assert swept_error_area(r, d) == pytest.approx(1.0)  # a 2 x 0.5 rectangle
    assert swept_error_area(d, d) == 0.0
    rng = np.random.default_rng(1)
    for _ in range(5):  # two non-crossing curves: area between them
        y = 0.2 + rng.uniform(0.1, 1.0) * (1 + np.sin(np.linspace(0, 3, 200)))
        lower = np.stack([np.linspace(0, 1, 200), np.zeros(200)], 1)
        upper = np.stack([np.linspace(0, 1, 200), y], 1)
        assert swept_error_area(upper, lower) == pytest.approx(similaritymeasures.area_between_two_curves(lower, upper), rel=1e-3)
    with pytest.raises(DimensionError, match="2-D"):
        swept_error_area(np.zeros((5, 3)), np.zeros((5, 3)))
    with pytest.raises(DimensionError, match="as many samples"):
        swept_error_area(r[:10], d, method="time")


def test_velocity_rmse_and_final_distance():
    a = np.zeros((4, 2))
    b = np.array([[3.0, 4.0], [0, 0], [0, 0], [0, 0]])
    assert velocity_rmse(a, b) == pytest.approx(np.sqrt(25 / 4))
    assert final_distance(np.array([[1.0, 1.0], [0.3, 0.4]])) == pytest.approx(0.5)
