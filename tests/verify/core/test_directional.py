"""lyapcert.verify.core.directional: ``|gradV|^2 >= (u . gradV)^2 / |u|^2`` on a box, sound in floats.

* planted (rounding): directions ``u`` and lower bounds ``d_lo`` of ``u . g`` with ``g = u``
  (so ``|g|^2 = |u|^2`` exactly, and the bound must not exceed it), chosen where the same
  formula in round-to-nearest *does* exceed it; with the roundings the bound stays below the
  exact value (checked in rationals);
* planted (a case): a box where ``u . gradV`` changes sign has no bound (0): squaring a
  negative ``d_lo`` would claim ``|gradV| > 0`` where ``gradV`` vanishes;
* property (hypothesis): for random small networks and random boxes, the bound lies below
  ``|gradV|^2`` at float64 samples of the box;
* the width classes that do not pay are skipped (0), never given a bound.
"""

from __future__ import annotations

from fractions import Fraction

import casadi as ca
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.verify.core import directional
from lyapcert.verify.core.directional import DirectionalBound, directional_grad_sq_lower
from lyapcert.verify.interval.graph import faithful_sx


def _exact_sq_norm(u: np.ndarray) -> Fraction:
    return sum((Fraction(float(v)) ** 2 for v in u), Fraction(0))


def _float_below(q: Fraction) -> float:
    """The largest float64 not above ``q``."""
    f = float(q)
    return f if Fraction(f) <= q else float(np.nextafter(f, -np.inf))


def _planted_cases(count: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """``(d_lo, u)``: ``d_lo`` the largest float below ``|u|^2`` (a valid lower bound of
    ``u . g`` for ``g = u``), for directions where round-to-nearest would overshoot."""
    rng = np.random.default_rng(5)
    us, ds = [], []
    while len(us) < count:
        u = rng.uniform(-2.0, 2.0, size=4)
        exact = _exact_sq_norm(u)
        d = _float_below(exact)
        naive = d * d / float(np.sum(u * u))
        if Fraction(naive) > exact:
            us.append(u)
            ds.append(d)
    return np.array(ds), np.array(us).T


def test_the_bound_never_exceeds_the_exact_norm_where_nearest_rounding_would():
    d_lo, u = _planted_cases()
    bound = directional_grad_sq_lower(d_lo, u)
    for k in range(u.shape[1]):
        assert Fraction(float(bound[k])) <= _exact_sq_norm(u[:, k])
    assert np.all(bound > 0)


def test_dropping_a_rounding_lets_the_planted_bound_lie(monkeypatch):
    """The planted cases are ones where the roundings matter: with every rounding of the
    formula made round-to-nearest, some bound exceeds the exact ``|g|^2``."""
    d_lo, u = _planted_cases(100)
    monkeypatch.setattr(directional, "round_up_sum", lambda s: s)
    monkeypatch.setattr(directional, "round_down", lambda s: s)
    monkeypatch.setattr(directional, "i_sq", lambda lo, hi: (lo * lo, hi * hi))
    bound = directional_grad_sq_lower(d_lo, u)
    assert any(Fraction(float(bound[k])) > _exact_sq_norm(u[:, k]) for k in range(u.shape[1]))


def test_a_sign_change_of_the_directional_derivative_gives_no_bound():
    """``V = (x0 - 0.3)^2 + (x1 + 0.2)^2`` on a box holding its minimum: ``gradV`` is 0 there,
    ``u . gradV`` takes both signs, and no positive bound may come out (``d_lo^2`` of the
    negative lower bound would be one)."""
    with faithful_sx():
        x = ca.SX.sym("x", 2)
        db = DirectionalBound((x[0] - 0.3) ** 2 + (x[1] + 0.2) ** 2, x, affine=True)
    lo, hi = np.array([[0.0, -0.5], [0.25, -0.3]]), np.array([[1.0, 0.5], [0.45, 0.0]])
    g2, d_lo = db.bounds(lo, hi)
    assert np.all(d_lo < 0) and np.all(g2 == 0.0)
    # the same formula without its d_lo > 0 case: d_lo^2 / |u|^2 > 0, a false |gradV| > 0
    assert np.all(directional_grad_sq_lower(-d_lo, np.ones((2, 2))) > 0)


def _network(x, W1, b1, w2, q):
    h = [ca.tanh(sum(W1[i, j] * x[j] for j in range(x.numel())) + b1[i]) for i in range(W1.shape[0])]
    return sum(w2[i] * h[i] for i in range(len(h))) + sum(q[j] * x[j] * x[j] for j in range(x.numel()))


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    width=st.sampled_from([1e-4, 1e-2, 0.1, 0.5]),
    affine=st.booleans(),
)
def test_the_bound_lies_below_the_gradient_norm_at_samples(seed, width, affine):
    rng = np.random.default_rng(seed)
    n, m = 3, 4
    W1, b1, w2, q = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=m), rng.uniform(0.1, 2, n)
    with faithful_sx():
        x = ca.SX.sym("x", n)
        V = _network(x, W1, b1, w2, q)
        db = DirectionalBound(V, x, affine=affine)
        grad = ca.Function("g", [x], [ca.gradient(V, x)])
    c = rng.uniform(-2, 2, size=(16, n))
    lo, hi = c - width / 2, c + width / 2
    g2, _ = db.bounds(lo, hi)
    for b in range(lo.shape[0]):
        P = rng.uniform(lo[b], hi[b], size=(32, n))
        P[0], P[1] = lo[b], hi[b]
        G = np.array(grad.map(32)(P.T), dtype=float)
        assert g2[b] <= np.min(np.sum(G * G, axis=0)) * (1 + 1e-12)
    if width <= 1e-2:  # small boxes away from critical points: the bound is of use
        assert np.mean(g2 > 0) > 0.5


def test_width_classes_that_do_not_pay_are_skipped_not_bounded():
    with faithful_sx():
        x = ca.SX.sym("x", 2)
        db = DirectionalBound(ca.exp(x[0]) + x[1] ** 2, x, affine=True)
    lo = np.tile([0.5, 0.5], (200, 1))
    hi = lo + 0.25
    need = np.full(200, np.inf)  # nothing the bound gives is enough: it never pays
    first = db.grad_sq_lower(lo, hi, need)
    assert np.count_nonzero(first) == 200  # the first tries of a class are all evaluated
    later = db.grad_sq_lower(lo, hi, need)
    assert 0 < np.count_nonzero(later) <= 200 // directional.PROBE_EVERY + 1  # probes only
    assert np.all((later == 0) | (later == first))
