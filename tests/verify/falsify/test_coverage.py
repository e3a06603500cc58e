"""lyapcert.verify.falsify.coverage: the coverage numbers on sets where they are known, and the
dispersion estimate never above the true covering radius (a lower estimate)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.verify.falsify.coverage import AXIS_BINS, coverage, grid_dispersion


def regular_grid(resolution):
    axes = [np.linspace(0.0, 1.0, m) for m in resolution]
    return np.array(list(itertools.product(*axes)))


def nearest(U, P):
    """Brute-force nearest-sample distances of the rows of P."""
    return np.sqrt(((P[:, None, :] - U[None, :, :]) ** 2).sum(-1)).min(axis=1)


@pytest.mark.parametrize("resolution", [[3, 3], [21, 21], [5, 5, 5], [4, 7, 3], [4, 4, 4, 4]])
def test_a_regular_grid_has_its_known_dispersion_and_projections(resolution):
    """The deep hole of a grid is the centre of a cell: half of the cell's diagonal."""
    U = regular_grid(resolution)
    exact = grid_dispersion(resolution)
    assert exact == pytest.approx(0.5 * math.sqrt(sum(1 / (m - 1) ** 2 for m in resolution)), rel=1e-15)
    cov = coverage(U, 2000, 0.1, np.random.default_rng(0))
    assert cov["dispersion"] <= exact * (1 + 1e-12)  # a lower estimate
    assert cov["dispersion"] >= exact * (1 - 1e-4), (cov["dispersion"], exact)  # and a sharp one here
    hole = np.array(cov["hole"])
    assert nearest(U, hole[None])[0] == pytest.approx(cov["dispersion"], rel=1e-12)
    assert cov["axis_bins_min"] == min(resolution) / AXIS_BINS
    assert cov["axis_bins_mean"] == pytest.approx(np.mean(resolution) / AXIS_BINS)
    assert cov["samples"] == U.shape[0] and cov["probes"] == 2000


def test_the_fraction_within_a_radius_of_one_point_is_the_ball_volume():
    """One sample at the centre of the square: the fraction of the square within r is pi r^2."""
    r, probes = 0.3, 20_000
    cov = coverage(np.array([[0.5, 0.5]]), probes, r, np.random.default_rng(1))
    assert abs(cov["within"] - math.pi * r**2) < 5 * cov["within_stderr"]
    assert cov["within_stderr"] == pytest.approx(math.sqrt(cov["within"] * (1 - cov["within"]) / probes))
    assert cov["dispersion"] == pytest.approx(math.sqrt(0.5), rel=1e-6)  # the corners
    assert cov["median_distance"] == pytest.approx(math.sqrt(0.5 / math.pi), rel=0.02)  # pi d^2 = 1/2


def test_sobol_projections_fill_every_bin_and_no_probes_measure_nothing():
    from lyapcert.verify.falsify.points import sobol_in

    U = sobol_in(np.zeros(12), np.ones(12), 256, 0)
    cov = coverage(U, 0, 0.1, np.random.default_rng(0))
    assert cov["axis_bins_min"] == 1.0 and cov["dispersion"] is None and cov["within"] is None


@settings(deadline=None)
@given(
    n=st.integers(1, 3),
    count=st.integers(1, 12),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_dispersion_estimate_is_a_distance_of_a_point_of_the_box_never_above_the_truth(n, count, seed):
    """The estimate is the nearest-sample distance of a point of the cube (so it cannot exceed
    the covering radius), and the covering radius is at most the largest nearest-sample
    distance on a fine grid plus that grid's own covering radius (the distance is 1-Lipschitz)."""
    rng = np.random.default_rng(seed)
    U = rng.uniform(size=(count, n))
    cov = coverage(U, 300, 0.2, np.random.default_rng(seed + 1))
    hole = np.array(cov["hole"])
    assert np.all((0 <= hole) & (hole <= 1)), hole
    assert nearest(U, hole[None])[0] == pytest.approx(cov["dispersion"], rel=1e-12, abs=1e-15)
    fine = [{1: 2001, 2: 201, 3: 41}[n]] * n
    upper = nearest(U, regular_grid(fine)).max() + grid_dispersion(fine)
    assert cov["dispersion"] <= upper * (1 + 1e-12)
