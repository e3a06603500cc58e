"""Sum-of-squares lower bounds on a box (:mod:`lyapcert.verify.core.putinar`).

* exactness: the polynomial of ``m^T Q m`` (and restricted to a box) equals the energy;
* property: for random SOS energies, boxes and faces, the proved bound is below ``V`` sampled
  there, and finite;
* planted (the solver is not trusted): a solver that overstates ``t``, or returns an indefinite
  Gram matrix, or garbage, gives a bound that is still below ``V`` sampled on the box. Each fails
  if the exact residual is dropped from the bound.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.energies.base import numpy_weights
from lyapcert.verify.core import putinar
from lyapcert.verify.core.putinar import fraction_ceil, fraction_floor, gram_polynomial, on_box, putinar_lower_bound
from tests.helpers import random_energy


def _evaluate(poly, X):
    out = np.zeros(len(X))
    for g, v in poly.items():
        out += float(v) * np.prod(X ** np.array(g), axis=1)
    return out


def _energy(dim, seed, degree=2):
    return random_energy("sos", dim, seed, weight_scale=1.5, degree=degree).double()


def _values(energy, X):
    with torch.no_grad():
        return energy(torch.tensor(X)).numpy().ravel()


def _box(rng, dim, face):
    lo = -rng.uniform(0.3, 2.0, dim)
    hi = rng.uniform(0.3, 2.0, dim)
    if face is not None:
        lo[face] = hi[face] = [lo[face], hi[face]][int(rng.integers(2))]
    return lo, hi


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), dim=st.integers(2, 4), degree=st.integers(1, 2))
def test_the_polynomial_is_the_energy_on_the_box(seed, dim, degree):
    energy = _energy(dim, seed, degree)
    rng = np.random.default_rng(seed)
    poly = gram_polynomial(energy.exponents, numpy_weights(energy.Q))
    X = rng.normal(size=(50, dim))
    assert np.allclose(_evaluate(poly, X), _values(energy, X), rtol=1e-10, atol=1e-12)
    lo, hi = _box(rng, dim, None)
    p, free = on_box(poly, lo, hi)
    Y = rng.uniform(-1, 1, (50, len(free)))
    assert np.allclose(_evaluate(p, Y), _values(energy, (lo + hi) / 2 + (hi - lo) / 2 * Y), rtol=1e-9, atol=1e-12)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000), dim=st.integers(2, 4), on_face=st.booleans())
def test_the_bound_is_below_v_sampled_on_the_box(seed, dim, on_face):
    energy = _energy(dim, seed)
    rng = np.random.default_rng(seed)
    lo, hi = _box(rng, dim, int(rng.integers(dim)) if on_face else None)
    b = putinar_lower_bound(gram_polynomial(energy.exponents, numpy_weights(energy.Q)), lo, hi)
    X = rng.uniform(lo, hi, (20_000, dim))
    assert np.isfinite(b.lower) and b.status.startswith("optimal")
    assert b.lower <= _values(energy, X).min()


def _shift_constant(t, G):
    """``t + delta`` and ``G_0 - delta e_0 e_0^T`` (``e_0``: the constant monomial): the identity
    ``p - t = m^T G_0 m + ...`` still holds exactly, but ``G_0`` is indefinite."""
    delta = G[0][0, 0] + 0.5
    G0 = G[0].copy()
    G0[0, 0] -= delta
    assert np.linalg.eigvalsh(G0).min() < 0
    return t + delta, [G0, *G[1:]]


@pytest.mark.parametrize(
    "lie",
    [
        lambda t, G: (t + 0.5, G),  # t overstated
        lambda t, G: _shift_constant(t, G),  # the same identity with an indefinite G_0
        lambda t, G: (t + 0.1, [g + 0.3 * np.random.default_rng(0).normal(size=g.shape) for g in G]),  # garbage
    ],
    ids=["t overstated", "indefinite grams", "perturbed grams"],
)
def test_a_lying_solver_cannot_lift_the_bound(monkeypatch, lie):
    energy = _energy(3, 7)
    lo, hi = np.array([-1.0, -0.8, 0.5]), np.array([1.0, 1.2, 0.5])
    poly = gram_polynomial(energy.exponents, numpy_weights(energy.Q))
    honest = putinar_lower_bound(poly, lo, hi)
    real = putinar._solve

    def solve(*args):
        t, grams, status = real(*args)
        t2, g2 = lie(t, grams)
        return t2, g2, status

    monkeypatch.setattr(putinar, "_solve", solve)
    lied = putinar_lower_bound(poly, lo, hi)
    X = np.random.default_rng(1).uniform(lo, hi, (50_000, 3))
    assert lied.lower <= _values(energy, X).min()
    assert lied.lower <= honest.lower + 1e-9


def test_rounding_of_fractions_is_outward():
    q = Fraction(1, 3)
    assert Fraction(fraction_floor(q)) <= q <= Fraction(fraction_ceil(q))
    assert fraction_floor(Fraction(10) ** 400) > 1e308 and fraction_floor(-(Fraction(10) ** 400)) == -np.inf
    tiny = Fraction(1, 10**400)
    assert Fraction(fraction_floor(tiny)) <= tiny <= Fraction(fraction_ceil(tiny)) and fraction_ceil(tiny) > 0


def test_a_fixed_point_box_gives_the_value():
    energy = _energy(2, 3)
    poly = gram_polynomial(energy.exponents, numpy_weights(energy.Q))
    x = np.array([0.3, -0.7])
    b = putinar_lower_bound(poly, x, x)
    assert b.lower <= _values(energy, x[None])[0] <= b.lower * (1 + 1e-12) + 1e-300
