"""The registry of given systems (lyapcert/given/systems.py): every twin of every field against
the equations of peer-systems.md written out again here, the equilibrium, the analytic levels
and the escape sets' premises."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.errors import InvalidInputError, UnknownNameError
from lyapcert.given import systems, truth


def reference(name: str, X: np.ndarray) -> np.ndarray:
    """The fields as peer-systems.md prints them, independently of systems.py."""
    x1, x2 = X[:, 0], X[:, 1]
    if name == "van_der_pol_mu_1":
        return np.stack([-x2, x1 - (1 - x1**2) * x2], -1)
    if name == "van_der_pol_mu_3":
        return np.stack([-x2, x1 - 3 * (1 - x1**2) * x2], -1)
    if name == "two_machine":
        d = math.pi / 3
        return np.stack([x2, -0.5 * x2 - (np.sin(x1 + d) - np.sin(d))], -1)
    x3 = X[:, 2]
    if name == "poly_1":
        return np.stack([-(x1**3) - x1 * x3**2, -x2 - x1**2 * x2, -x3 + 3 * x1**2 * x3 - 3 * x3], -1)
    A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-576, -2400, -4180, -3980.0]])
    return X @ A.T


def test_registry_names_and_lookup():
    assert systems.names() == ("van_der_pol_mu_1", "van_der_pol_mu_3", "two_machine", "poly_1", "hi_ord_4")
    s = systems.get("Van-der-Pol_mu_1")
    assert s is systems.get("van_der_pol_mu_1") and systems.get(s) is s
    assert (s.dim, s.domain) == (2, ((-2.5, -3.5), (2.5, 3.5)))
    with pytest.raises(UnknownNameError, match="unknown system 'vdp'.*van_der_pol_mu_1.*hi_ord_4"):
        systems.get("vdp")


@pytest.mark.parametrize("name", systems.NAMES)
@settings(max_examples=10)
@given(seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([1e-6, 1.0, 3.0]))
def test_the_three_twins_agree_with_the_printed_equations(name, seed, scale):
    s = systems.get(name)
    X = np.random.default_rng(seed).uniform(s.lo, s.hi, (64, s.dim)) * scale
    want = reference(name, X)
    tol = 1e-12 * (1 + np.abs(want))
    assert np.all(np.abs(s.field_numpy(X) - want) <= tol)
    assert np.all(np.abs(np.array(s.field_casadi.map(len(X))(X.T)).T - want) <= tol)
    assert np.all(np.abs(s.field_torch(torch.tensor(X)).numpy() - want) <= tol)


@pytest.mark.parametrize("name", systems.NAMES)
def test_the_origin_is_an_equilibrium_and_the_twins_differentiate(name):
    s = systems.get(name)
    zero = np.zeros((1, s.dim))
    assert np.array_equal(s.field_numpy(zero), zero)
    assert np.array_equal(np.array(s.field_casadi(zero[0])).ravel(), zero[0])
    x = torch.zeros(3, s.dim, dtype=torch.float32, requires_grad=True)
    out = s.field_torch(x)
    assert out.dtype == torch.float32 and out.shape == (3, s.dim)
    (g,) = torch.autograd.grad(out[:, 0].sum(), x)
    # df1/dx at 0 is the first row of the linearisation, against a central difference
    h, A = 1e-6, s.linearisation()
    fd = np.stack([(s.field_numpy(h * e[None]) - s.field_numpy(-h * e[None]))[0] / (2 * h) for e in np.eye(s.dim)], 1)
    assert np.allclose(A, fd, atol=1e-6)
    assert np.allclose(g[0].numpy(), A[0], atol=1e-6)


@pytest.mark.parametrize("name", ["van_der_pol_mu_1", "van_der_pol_mu_3", "two_machine", "hi_ord_4"])
def test_the_linearisation_quadratic_solves_the_lyapunov_equation(name):
    s = systems.get(name)
    A, P = s.linearisation(), s.lyapunov_matrix()
    assert np.allclose(A.T @ P + P @ A, -np.eye(s.dim), atol=1e-8 * np.abs(P).max())
    assert np.linalg.eigvalsh(P).min() > 0
    x = np.random.default_rng(0).normal(size=s.dim)
    assert float(s.quadratic_energy()(x)) == pytest.approx(x @ P @ x, rel=1e-12)


def test_poly_1_is_not_hurwitz_and_uses_fossils_quadratic():
    s = systems.get("poly_1")
    assert np.linalg.eigvals(s.linearisation()).real.max() == 0
    assert np.array_equal(s.lyapunov_matrix(), np.eye(3))
    bad = dataclasses.replace(s, quadratic="lyapunov")
    with pytest.raises(InvalidInputError, match="not Hurwitz"):
        bad.lyapunov_matrix()


def test_poly_1_analytic_level_is_the_least_V_where_Vdot_vanishes():
    """c* = 4 + 2 sqrt(3): below it Vdot < 0 at sampled points; at the minimiser Vdot = 0, so no
    larger level holds (a wrong c*, e.g. a dropped factor 2, fails one side)."""
    s = systems.get("poly_1")
    c = s.known.sublevel["x^T x"]
    assert c == pytest.approx(7.464101615, abs=1e-9)
    u = 2 + 2 / math.sqrt(3)
    x = np.array([[math.sqrt(u), 0.0, math.sqrt(u**2 / (2 * u - 4))]])
    assert (x**2).sum() == pytest.approx(c, rel=1e-12)
    assert abs(2 * (x * s.field_numpy(x)).sum()) < 1e-12
    rng = np.random.default_rng(1)
    X = rng.normal(size=(200_000, 3))
    X *= (np.sqrt(c) * rng.random(len(X)) ** (1 / 3) / np.linalg.norm(X, axis=1))[:, None] * (1 - 1e-9)
    assert np.all((X * s.field_numpy(X)).sum(-1) < 0)


def test_hi_ord_4_analytic_level_is_the_least_V_on_the_box():
    s = systems.get("hi_ord_4")
    c, P = s.known.sublevel["x^T P x"], s.lyapunov_matrix()
    Pi = np.linalg.inv(P)
    i = int(np.argmax(np.diag(Pi)))
    x = 2.0 * Pi[:, i] / Pi[i, i]  # the minimiser of x^T P x on the face x_i = 2
    assert x[i] == pytest.approx(2.0) and np.all(np.abs(x) <= 2 + 1e-12)
    assert x @ P @ x == pytest.approx(c, rel=1e-9)
    rng = np.random.default_rng(2)
    F = rng.uniform(-2, 2, (100_000, 4))
    axis = rng.integers(0, 4, len(F))
    F[np.arange(len(F)), axis] = rng.choice([-2.0, 2.0], len(F))
    assert np.einsum("ij,jk,ik->i", F, P, F).min() >= c * (1 - 1e-12)
    assert 4.9e-4 < c < 5.1e-4 and np.linalg.cond(P) == pytest.approx(1.8e5, rel=0.05)


@pytest.mark.parametrize("mu, name", [(1.0, "van_der_pol_mu_1"), (3.0, "van_der_pol_mu_3")])
def test_van_der_pol_escape_disc_holds_the_limit_cycle(mu, name):
    """The escape set is sound only if the whole cycle lies inside its disc (and the domain)."""
    s = systems.get(name)
    cyc = truth.limit_cycle(mu, 20_000)
    assert not s.escape(cyc).any()
    assert np.all((cyc > np.array(s.lo)) & (cyc < np.array(s.hi)))


def test_two_machine_escape_set_never_converges():
    s = systems.get("two_machine")
    rng = np.random.default_rng(3)
    X = rng.uniform([systems.SADDLE, -3], [3, 1.5], (4000, 2))
    X = X[s.escape(X)][:300]
    assert len(X) > 100
    E = systems.two_machine_energy(X)
    sim = truth.simulate(s, X, t_max=60.0)
    # the planted premise: every such trajectory stays right of the saddle and loses energy
    assert np.all(sim.final[:, 0] > systems.SADDLE) and np.all(systems.two_machine_energy(sim.final) <= E + 1e-9)
    assert systems.SADDLE_ENERGY == pytest.approx(1 - math.pi / 3 * math.sin(math.pi / 3), abs=1e-12)


def test_poly_1_converges_into_its_settle_ball_inside_the_analytic_region():
    """x1' = -x1^3 is slow (1/sqrt(2t)): with a settle ball of 1e-3 nothing would converge by
    t_max and every certified set would be reported as failing."""
    s = systems.get("poly_1")
    rng = np.random.default_rng(5)
    X = rng.normal(size=(60, 3))
    X *= (2.7 * rng.random(60)[:, None] ** (1 / 3)) / np.linalg.norm(X, axis=1)[:, None]
    assert s.settle_radius == 0.1 and np.all(truth.simulate(s, X, t_max=200.0).status == truth.CONVERGED)
