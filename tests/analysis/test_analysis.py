"""Analysis: radial contradictions, E1/E2 alignment, SEA, DTW, V_rmse."""

from __future__ import annotations

import numpy as np
import pytest
import similaritymeasures
import torch
from hypothesis import given
from hypothesis import strategies as st

from lyapcert.analysis.alignment import energy_alignment
from lyapcert.analysis.metrics import dtw_distance, final_distance, swept_error_area, velocity_rmse
from lyapcert.analysis.radial import is_radially_increasing, radial_contradictions, resolves
from lyapcert.energies import make
from lyapcert.errors import DimensionError, UnknownNameError


def loop_then_in(r0: float = 0.5, T: int = 400) -> np.ndarray:
    """Leave the ray at angle 0 at radius r0, turn once counterclockwise while the radius grows
    to 2 r0 (crossing the same ray again, twice as far out), go on a quarter turn, then go
    straight in to the target: a radial contradiction with ratio 2 on the ray at angle 0."""
    phi = np.linspace(0, 2.5 * np.pi, T)
    r = r0 * (1 + phi / (2 * np.pi))
    loop = np.stack([r * np.cos(phi), r * np.sin(phi)], 1)
    tail = np.linspace(1, 0, T // 4)[1:, None] * loop[-1]
    return np.concatenate([loop, tail])


def straight_in(T: int = 100) -> np.ndarray:
    s = np.linspace(0, 1, T)
    return np.stack([1 - s, 0.5 * (1 - s)], 1)


def test_contradiction_found_on_a_path_that_returns_farther_out():
    x = loop_then_in()
    res = radial_contradictions(x)
    assert res.found and res.worst_ratio == pytest.approx(2.0, rel=1e-3)
    w = res.witnesses[0]
    assert w.t1 < w.t2 and np.linalg.norm(w.point2) > np.linalg.norm(w.point1)
    # both points on one ray: same direction
    d1, d2 = w.point1 / np.linalg.norm(w.point1), w.point2 / np.linalg.norm(w.point2)
    assert d1 @ d2 > 1 - 1e-6


def test_no_contradiction_on_straight_lines_and_inward_spirals():
    assert not radial_contradictions(straight_in()).found
    s = np.linspace(0, 1, 500)
    spiral = np.stack([(1 - s) * np.cos(6 * np.pi * s), (1 - s) * np.sin(6 * np.pi * s)], 1)
    assert not radial_contradictions(spiral).found  # winds 3 times, always inward


def test_n_dimensional_search_agrees_on_a_lifted_path():
    x2 = loop_then_in()
    x3 = np.concatenate([x2, 0.0 * x2[:, :1]], 1)
    assert radial_contradictions(x3, angle_tol=np.deg2rad(1.0)).found
    assert not radial_contradictions(np.concatenate([straight_in(), np.zeros((100, 1))], 1)).found


def test_radially_increasing_energy_never_resolves_a_witness():
    x = loop_then_in()
    res = radial_contradictions(x)
    for name in ("qf", "neum", "icnn", "wsaqf"):
        V = make(name, 2)
        assert is_radially_increasing(V, 2.0)[0], name
        assert not resolves(V, res.witnesses).any(), name


def test_radial_increase_check_detects_a_bent_energy():
    """A REF with a fast-turning rotation is not increasing along straight rays of x."""
    torch.manual_seed(0)
    ref = make("ref", 2)
    with torch.no_grad():
        ref.rotation_nets[0].layers[-1].weight.mul_(40.0)
        ref.direction_nets.weights[-1][0].mul_(20.0)  # omega varies strongly with direction
    increasing, share = is_radially_increasing(ref, 2.0)
    assert not increasing and share > 0.05


def test_alignment_of_the_fixed_quadratic_on_a_straight_inward_path():
    x = straight_in()
    v = np.gradient(x, axis=0)
    al = energy_alignment(None, x[:-1], v[:-1])
    assert al.e1 == pytest.approx(0.0, abs=1e-12) and al.e2 == pytest.approx(1 + np.tanh(-10), abs=1e-12)
    assert al.violating_share == 0.0
    al_up = energy_alignment(None, x[:-1], -v[:-1])
    assert al_up.e1 == pytest.approx(2.0) and al_up.violating_share == 1.0


def test_alignment_excludes_zero_velocities_and_offers_the_printed_form():
    x = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    v = np.array([[-1.0, 0.0], [0.0, 0.0], [0.0, -3.0]])
    al = energy_alignment(make("qf", 2), x, v)
    assert al.n_excluded == 1 and al.used.tolist() == [True, False, True]
    paper = energy_alignment(None, x, v, form="paper")
    # gradV . v / (|x| |gradV|) = -|v| cos-like: scale-dependent, here -3/sqrt(2) * ... for sample 3
    assert paper.cosine[1] == pytest.approx((2 * 1 * 0 + 2 * 1 * -3) / (np.sqrt(2) * np.sqrt(8)))
    with pytest.raises(UnknownNameError):
        energy_alignment(None, x, v, form="other")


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
