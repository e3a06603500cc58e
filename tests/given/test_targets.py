"""The cost-to-go target of lyapcert.given.targets against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_continuous_lyapunov

from lyapcert.given.targets import Target, cost_to_go, default_step, is_linear, lyapunov_tail, zubov_rate


def stable_matrix(a: float, b: float, w: float) -> np.ndarray:
    return np.array([[-a, w], [-w, -b]])


@settings(deadline=None, max_examples=10)
@given(
    st.floats(0.5, 3.0), st.floats(0.5, 3.0), st.floats(-2.0, 2.0),
    st.lists(st.floats(-2.0, 2.0), min_size=2, max_size=2).filter(lambda v: np.hypot(*v) > 0.2),
)  # fmt: skip
def test_linear_cost_to_go_is_the_lyapunov_quadratic(a, b, w, x0):
    """For x' = A x, J(x0) = x0^T P x0 with A^T P + P A = -I, up to the trapezoid rule's
    relative error (2 |lambda| dt)^2 / 12 <= 1.1e-4 here."""
    A = stable_matrix(a, b, w)
    P = solve_continuous_lyapunov(A.T, -np.eye(2))
    X = np.array([x0])
    J = cost_to_go(lambda Z: Z @ A.T, X, A, dt=0.005, horizon=40.0, exact_linear=False)
    expected = float(X[0] @ P @ X[0])
    assert abs(J[0] - expected) <= 2e-4 * expected


def test_the_tail_is_added_at_the_horizon():
    """x' = -x from (1, 0) for 3 s ends at exp(-3) = 0.05, inside 100 r_tail: J = 1/2 with the
    tail x^T P x; dropped, J would be (1 - exp(-6)) / 2, 2.5e-3 too small."""
    A = -np.eye(2)
    J = cost_to_go(lambda Z: Z @ A.T, np.array([[1.0, 0.0]]), A, dt=0.005, horizon=3.0, exact_linear=False)
    assert abs(J[0] - 0.5) <= 1e-5


def test_escape_and_the_horizon_count_as_outside():
    A = np.array([[0.0, -1.0], [1.0, -1.0]])
    vdp = lambda Z: np.stack([-Z[:, 1], Z[:, 0] - (1 - Z[:, 0] ** 2) * Z[:, 1]], -1)  # noqa: E731
    J = cost_to_go(vdp, np.array([[0.5, 0.5], [2.5, 0.0], [0.0, 3.2]]), A, horizon=30.0, blow=10.0, j_max=1e3)
    assert np.isfinite(J[0]) and np.isinf(J[1]) and np.isinf(J[2])
    # a centre (not attracting): no tail, never settles, counted outside
    C = np.array([[0.0, 1.0], [-1.0, 0.0]])
    assert lyapunov_tail(C) is None
    assert np.isinf(cost_to_go(lambda Z: Z @ C.T, np.array([[1.0, 0.0]]), C, horizon=5.0))[0]


def test_a_stiff_linearisation_shortens_the_step():
    A = np.diag([-1.0, -4000.0])
    assert default_step(A, 0.01) == 1.0 / 4000.0 and default_step(np.diag([-1.0, -2.0]), 0.01) == 0.01


@settings(deadline=None, max_examples=10)
@given(st.floats(0.5, 3.0), st.floats(0.5, 3.0), st.floats(-2.0, 2.0), st.integers(0, 2**31 - 1))
def test_a_linear_field_gets_the_closed_form_and_a_nonlinear_one_is_simulated(a, b, w, seed):
    """The closed form x^T P x for x' = A x (no simulation: a horizon of one step would leave J
    far too small); a cubic term of 1e-2 is not linear, so it is simulated (its J differs)."""
    A = stable_matrix(a, b, w)
    P = solve_continuous_lyapunov(A.T, -np.eye(2))
    X = np.random.default_rng(seed).uniform(-2.0, 2.0, (50, 2))
    J = cost_to_go(lambda Z: Z @ A.T, X, A, dt=0.01, horizon=0.01)
    assert np.allclose(J, np.einsum("ij,jk,ik->i", X, P, X), rtol=1e-12, atol=0.0)

    def cubic(Z: np.ndarray) -> np.ndarray:
        return Z @ A.T - 1e-2 * Z**3

    assert is_linear(lambda Z: Z @ A.T, X, A) and not is_linear(cubic, X, A)
    assert not np.allclose(cost_to_go(cubic, X, A, dt=0.01, horizon=0.01), J, rtol=1e-3)


@settings(deadline=None, max_examples=40)
@given(st.sampled_from(["log", "zubov"]), st.floats(1e-3, 5.0), st.floats(0.0, 60.0))
def test_the_rate_is_the_derivative_of_the_target(kind, alpha, j):
    """d/dt phi(J) = phi'(J) dJ/dt: the rate must be phi's derivative (central difference)."""
    t = Target(kind, alpha)
    h = 1e-5 * max(1.0, j)
    fd = (t.value(j + h) - t.value(max(j - h, 0.0))) / (j + h - max(j - h, 0.0))
    assert float(t.rate(j)) == pytest.approx(float(fd), rel=1e-5, abs=1e-12)
    assert float(t.value(0.0)) == 0.0 and float(t.rate(j)) > 0.0


@settings(deadline=None, max_examples=10)
@given(st.floats(0.5, 6.0), st.floats(0.0, 3.0), st.integers(0, 2**31 - 1))
def test_the_zubov_rate_makes_the_target_linear_in_the_distance(s, b, seed):
    """A planted boundary, the unit circle, with J = s log(1 / dist) + b inside: the estimated
    alpha is 1 / s (the grid of samples makes dist a little larger than the true one)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.3, 1.3, (40_000, 2))
    r = np.linalg.norm(X, axis=1)
    J = np.where(r < 1.0, s * -np.log(np.maximum(1.0 - r, 1e-12)) + b, np.inf)
    alpha = zubov_rate(X, J, 0.5 * s + b, 4.0 * s + b)
    assert alpha is not None and alpha == pytest.approx(1.0 / s, rel=0.1)
    assert zubov_rate(X[r < 1.0], J[r < 1.0], 0.0, 100.0) is None  # no sample outside


def test_a_bad_target_is_refused():
    with pytest.raises(ValueError, match="'log' or 'zubov'"):
        Target("exp")
    with pytest.raises(ValueError, match="alpha > 0"):
        Target("zubov", 0.0)
