"""The tangent-plane lower bound of a convex ``V`` on a box (:mod:`lyapcert.verify.core.tangent`,
:meth:`~lyapcert.verify.core.bounds.Bounders.energy_bounds` with ``convex=True``).

* property: for random weights of every family declared convex (QF, WSAQF, ICNN) and random
  boxes, the bound never exceeds ``V`` sampled in the box, and it is used (it beats the
  enclosure on some boxes);
* exact arithmetic: on random positive definite quadratics the pair-of-planes bound is below
  ``V`` at the box's vertices and random points computed in rationals;
* planted (premise): the same bound forced on non-convex energies (SOS with a second minimum,
  NEUM, REF) lies on some box: convexity is what it rests on, and ``declares_convex`` refuses
  them, a subclass, a patched instance and a quadratic whose float64 matrix is not definite.
"""

from __future__ import annotations

from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.energies import make
from lyapcert.energies.qf import QuadraticEnergy
from lyapcert.verify.core.bounds import ROUTE_TANGENT, Bounders
from lyapcert.verify.core.problem import Problem
from lyapcert.verify.core.tangent import Plane, two_plane_lower
from lyapcert.verify.globally.families import declares_convex
from tests.helpers import random_energy

CONVEX = ("qf", "wsaqf", "icnn")


def _bounders(energy, convex: bool) -> Bounders:
    return Bounders.build(Problem(energy, None), None, False, False, True, True, convex=convex)[0]


def _random_boxes(rng, n: int, count: int, scale: float) -> tuple[np.ndarray, np.ndarray]:
    c = rng.uniform(-scale, scale, size=(count, n))
    h = rng.uniform(0.01, 0.3, size=(count, n)) * scale
    return c - h, c + h


def _sampled_min(energy, lo: np.ndarray, hi: np.ndarray, per_box: int = 300, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    B, n = lo.shape
    P = rng.uniform(np.repeat(lo, per_box, axis=0), np.repeat(hi, per_box, axis=0))
    corners = rng.integers(0, 2, size=(B * per_box // 3, n)).astype(bool)  # vertices too (often the minimum)
    idx = np.repeat(np.arange(B), per_box)[: corners.shape[0]]
    P[: corners.shape[0]] = np.where(corners, hi[idx], lo[idx])
    with torch.no_grad():
        V = energy(torch.as_tensor(P, dtype=torch.float64)).numpy()
    return V.reshape(B, per_box).min(axis=1)


@pytest.mark.parametrize("family", CONVEX)
@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), dim=st.integers(2, 6))
def test_the_tangent_bound_never_exceeds_v_on_a_box(family, seed, dim):
    energy = random_energy(family, dim, seed, weight_scale=2.0).double()
    assert declares_convex(energy)
    rng = np.random.default_rng(seed)
    lo, hi = _random_boxes(rng, dim, 64, 1.5)
    v_lo, route, *_ = _bounders(energy, True).energy_bounds(lo, hi)
    assert np.all(v_lo <= _sampled_min(energy, lo, hi, seed=seed))


@pytest.mark.parametrize("family", CONVEX)
def test_the_tangent_bound_is_used_and_tighter(family):
    energy = random_energy(family, 6, 3).double()
    rng = np.random.default_rng(1)
    lo, hi = _random_boxes(rng, 6, 256, 1.0)
    plain, *_ = _bounders(energy, False).energy_bounds(lo, hi)
    v_lo, route, *_ = _bounders(energy, True).energy_bounds(lo, hi)
    assert np.all(v_lo >= plain)
    assert np.count_nonzero(route == ROUTE_TANGENT) >= 10
    assert np.all(v_lo[route == ROUTE_TANGENT] > plain[route == ROUTE_TANGENT])


def _exact_quadratic(P: np.ndarray, x: np.ndarray) -> Fraction:
    q = [Fraction(float(v)) for v in x]
    return sum(Fraction(float(P[i, j])) * q[i] * q[j] for i in range(len(q)) for j in range(len(q)))


def _exact_plane(P: np.ndarray, p: np.ndarray) -> Plane:
    """The plane of ``x^T P x`` at ``p`` with ``V(p)`` and ``gradV(p) = 2 P p`` as float
    intervals around their exact values (one ulp out)."""
    v = _exact_quadratic(P, p)
    q = [Fraction(float(t)) for t in p]
    g = [2 * sum(Fraction(float(P[i, j])) * q[j] for j in range(len(q))) for i in range(len(q))]
    down = lambda f: np.nextafter(float(f), -np.inf)  # noqa: E731
    up = lambda f: np.nextafter(float(f), np.inf)  # noqa: E731
    return Plane(p[None], np.array([down(v)]), np.array([[down(t)] for t in g]), np.array([[up(t)] for t in g]))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), dim=st.integers(2, 5))
def test_the_pair_of_planes_is_below_v_in_exact_arithmetic(seed, dim):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(dim, dim))
    P = A @ A.T + 10.0 ** rng.uniform(-4, 0) * np.eye(dim)
    lo, hi = _random_boxes(rng, dim, 1, 1.0)
    c = 0.5 * (lo + hi)
    first = _exact_plane(P, c[0])
    vert = first.minimising_vertex(lo, hi)
    bound = two_plane_lower(first, _exact_plane(P, vert[0]), lo, hi)[0]
    points = [np.where(rng.integers(0, 2, dim).astype(bool), hi[0], lo[0]) for _ in range(16)]
    points += [rng.uniform(lo[0], hi[0]) for _ in range(16)] + [vert[0]]
    assert all(Fraction(float(bound)) <= _exact_quadratic(P, p) for p in points)


def _sos_with_a_second_minimum():
    """SOS in 2-D with ``V(t e_1) = t^2 - 1.95 t^3 + t^4``: a second local minimum on the ray."""
    energy = make("sos", 2).double()
    Q = np.eye(energy.size)
    Q[0, 2] = Q[2, 0] = -1.95 / 2  # couples x1 and x1^2
    energy.set_gram_matrix(Q + 2e-3 * np.eye(energy.size))
    return energy


@pytest.mark.parametrize("family", ("sos", "neum", "ref"))
def test_the_bound_forced_on_a_non_convex_energy_lies(family):
    energy = _sos_with_a_second_minimum() if family == "sos" else random_energy(family, 2, 5, weight_scale=3.0).double()
    assert not declares_convex(energy)
    rng = np.random.default_rng(2)
    lo, hi = _random_boxes(rng, 2, 2048, 1.5)
    v_lo, *_ = _bounders(energy, True).energy_bounds(lo, hi)
    assert np.any(v_lo > _sampled_min(energy, lo, hi, per_box=60))


def test_declares_convex_refuses_what_it_cannot_check():
    assert all(declares_convex(make(f, 3)) for f in CONVEX)

    class Sub(QuadraticEnergy):
        pass

    assert not declares_convex(Sub(3))
    patched = make("qf", 3)
    patched._casadi = lambda x: -ca.dot(x, x)  # the twin replaced on the instance
    assert not declares_convex(patched)
    broken = make("qf", 3).double()
    with torch.no_grad():
        broken.L.fill_(0.0)
        broken.L[0, 0] = 1e9  # P = L L^T + eps I: eps lost in float64 beside 1e18
    assert not declares_convex(broken)


def test_the_pair_proves_v_positive_where_the_centre_plane_cannot():
    """An ill-conditioned quadratic (8-D, curvatures 1e-2 .. 1e2) on random boxes: where the
    plane at the centre alone is below 0, the pair of planes proves ``V > 0`` on many boxes,
    and never above ``V`` sampled there."""
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.normal(size=(8, 8)))
    P = Q @ np.diag(np.logspace(-2, 2, 8)) @ Q.T
    energy = make("qf", 8).double()
    energy.set_gram_matrix(P)
    lo, hi = _random_boxes(rng, 8, 512, 1.0)
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    v_lo, *_ = _bounders(energy, True).energy_bounds(lo, hi)
    centre_only = np.einsum("bi,ij,bj->b", c, P, c) - np.einsum("bi,bi->b", np.abs(2 * c @ P), h)
    assert np.count_nonzero((v_lo > 0) & (centre_only < 0)) >= 50
    assert np.all(v_lo <= _sampled_min(energy, lo, hi, per_box=200))


def _exact_dual(planes, lo, hi, w: Fraction) -> Fraction:
    """``min_{x in box} (w L_1 + (1 - w) L_2)`` in rationals: per axis, the smaller end."""
    (p1, v1, g1), (p2, v2, g2) = planes
    F = lambda t: Fraction(float(t))  # noqa: E731
    total = w * F(v1) + (1 - w) * F(v2)
    for i in range(len(lo)):
        ends = [w * F(g1[i]) * (F(x) - F(p1[i])) + (1 - w) * F(g2[i]) * (F(x) - F(p2[i])) for x in (lo[i], hi[i])]
        total += min(ends)
    return total


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_the_pair_is_rounded_outward_where_it_is_exact(seed):
    """Planes with ``g_2 = -g_1``: at ``w = 1/2`` the combination is constant, so the bound there
    is exactly ``min_box max(L_1, L_2)`` (``V = max(L_1, L_2)`` is convex) -- a sum of products
    of arbitrary floats, which lands above the exact value about half the time unless every
    operation is rounded outward."""
    rng = np.random.default_rng(seed)
    n = 4
    lo = rng.uniform(-1, 0, n)
    hi = lo + rng.uniform(0.1, 1, n)
    p1, p2 = rng.uniform(lo, hi), rng.uniform(lo, hi)
    g1 = rng.normal(size=n)
    v1, v2 = rng.normal(), rng.normal()
    planes = ((p1, v1, g1), (p2, v2, -g1))
    first = Plane(p1[None], np.array([v1]), g1[:, None], g1[:, None])
    second = Plane(p2[None], np.array([v2]), -g1[:, None], -g1[:, None])
    bound = two_plane_lower(first, second, lo[None], hi[None])[0]
    best = max(_exact_dual(planes, lo, hi, Fraction(w)) for w in (0, 1, Fraction(1, 2)))
    assert Fraction(float(bound)) <= best
