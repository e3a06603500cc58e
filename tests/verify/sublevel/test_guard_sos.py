"""The guard of lyapcert's field on a whole box by one sum-of-squares certificate
(:func:`~lyapcert.verify.core.putinar.euler_margin`, :func:`~lyapcert.verify.sublevel.sos.guard_certificate`).

* property: where the certificate is proved, ``x . gradV > sqrt(gamma) V`` at every sampled point
  of the box (random SOS energies, boxes holding the origin, ``gamma`` up to 1), and it is
  proved on small boxes;
* planted: a box holding the planted SOS's second minimum (``gradV = 0`` there) is never proved
  (and the search then certifies no level through it),
  nor is a box where a lying solver overstates ``delta``;
* the sublevel search takes it for an SOS field past 2-D, every interior leaf proved by it, and
  ``guard_sos=True`` where it cannot apply is refused.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.energies.base import numpy_weights
from lyapcert.errors import InvalidInputError
from lyapcert.verify import largest_sublevel
from lyapcert.verify.core import putinar
from lyapcert.verify.core.putinar import euler_margin, gram_polynomial, kappa_for
from lyapcert.verify.sublevel.sos import inner_box_volume
from tests.energies.test_wsaqf_sos import SPURIOUS_B, planted_sos
from tests.helpers import random_energy


def _poly(V):
    return gram_polynomial(V.exponents, numpy_weights(V.Q))


def _euler_ratio_min(V, lo, hi, k=20_000, seed=0):
    X = torch.tensor(np.random.default_rng(seed).uniform(lo, hi, (k, lo.size)), requires_grad=True)
    v = V(X).reshape(-1)
    (g,) = torch.autograd.grad(v.sum(), X)
    return float(((g * X).sum(-1) / v).detach().min())


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000), dim=st.integers(2, 4), gamma=st.sampled_from([0.01, 0.5, 1.0]))
def test_a_proved_margin_holds_at_every_sampled_point(seed, dim, gamma):
    V = random_energy("sos", dim, seed, weight_scale=1.5, degree=2).double()
    rng = np.random.default_rng(seed)
    scale = float(rng.choice([0.05, 0.5, 2.0]))
    lo, hi = -scale * rng.uniform(0.2, 1.0, dim), scale * rng.uniform(0.2, 1.0, dim)
    cert = euler_margin(_poly(V), gamma, lo, hi)
    if cert.proved:
        assert _euler_ratio_min(V, lo, hi, seed=seed) > math.sqrt(gamma)
    if scale == 0.05:  # near the origin V is its quadratic part, x . gradV = 2 V
        assert cert.proved, cert


def test_kappa_is_at_least_sqrt_gamma_exactly():
    for gamma in (1e-8, 0.3, 0.5, 1.0, 2.0**-40):
        k = kappa_for(gamma)
        assert k**2 >= gamma and float(k) <= math.sqrt(gamma) * (1 + 1e-15)


def test_a_box_around_the_second_minimum_is_never_proved():
    V = planted_sos(2).double()
    t_min = (3 * SPURIOUS_B + math.sqrt(9 * SPURIOUS_B**2 - 32)) / 8
    lo, hi = np.array([-0.2, -0.3]), np.array([t_min + 0.1, 0.3])
    assert not euler_margin(_poly(V), 1e-8, lo, hi).proved
    assert euler_margin(_poly(V), 1e-8, -0.1 * np.ones(2), 0.1 * np.ones(2)).proved  # near the origin it is


def test_a_lying_solver_proves_nothing(monkeypatch):
    V = planted_sos(2).double()
    t_min = (3 * SPURIOUS_B + math.sqrt(9 * SPURIOUS_B**2 - 32)) / 8
    lo, hi = np.array([-0.2, -0.3]), np.array([t_min + 0.1, 0.3])
    real = putinar._solve_euler

    def overstated(*args):
        delta, grams, status = real(*args)
        return abs(delta) + 1.0, grams, status

    monkeypatch.setattr(putinar, "_solve_euler", overstated)
    assert not euler_margin(_poly(V), 1e-8, lo, hi).proved


def test_the_search_proves_condition_1_by_it():
    torch.manual_seed(0)
    V = random_energy("sos", 3, 3, weight_scale=1.0, degree=2).double()
    field = StableDynamics(V, hidden=[8]).double()
    box = (-0.1 * np.ones(3), 0.1 * np.ones(3))
    rep = largest_sublevel(V, field, box, global_route=False, time_limit=10, volume_boxes=2000)
    assert any(n.startswith("guard by a sum-of-squares certificate (proved)") for n in rep.notes), rep.notes
    assert rep.route_counts.get("guard_sos", 0) > 0 and set(rep.route_counts) == {"guard_sos"}
    off = largest_sublevel(V, field, box, global_route=False, time_limit=10, volume_boxes=2000, guard_sos=False)
    assert "guard_sos" not in off.route_counts


def test_guard_sos_true_needs_what_it_argues_from():
    V = make("qf", 3).double()
    field = StableDynamics(V, hidden=[8]).double()
    with pytest.raises(InvalidInputError, match="guard_sos=True"):
        largest_sublevel(V, field, (-np.ones(3), np.ones(3)), guard_sos=True, time_limit=5)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), dim=st.integers(2, 4), c=st.sampled_from([0.01, 0.1, 1.0]))
def test_the_proved_inner_box_lies_in_the_set(seed, dim, c):
    V = random_energy("sos", dim, seed, weight_scale=1.5, degree=2).double()
    lo, hi = -np.ones(dim), 0.7 * np.ones(dim)
    volume, box = inner_box_volume(V, c, lo, hi)
    assert box is not None and volume > 0  # V(0) = 0 < c: a small box is always provable
    a, b = box
    assert np.all(lo <= a) and np.all(b <= hi) and volume == pytest.approx(float(np.prod(b - a)))
    X = np.random.default_rng(seed).uniform(a, b, (20_000, dim))
    corners = np.array(np.meshgrid(*[[0, 1]] * dim)).reshape(dim, -1).T
    X[: len(corners)] = a + corners * (b - a)  # the corners too
    with torch.no_grad():
        assert float(V(torch.tensor(X)).max()) <= c


def test_no_level_through_a_second_minimum_when_the_guard_certificate_fails():
    """guard_sos=True on a 3-D box holding the planted second minimum: the certificate fails, so the
    interior is left to the engine, and no level at or above ``V`` there is certified (with the
    failed certificate taken as proved, ``c = 0.087`` was certified above ``V = 0.0443`` there)."""
    torch.manual_seed(0)
    V = planted_sos(3).double()
    field = StableDynamics(V, hidden=[8]).double()
    t_min = (3 * SPURIOUS_B + math.sqrt(9 * SPURIOUS_B**2 - 32)) / 8
    with torch.no_grad():
        v_min = float(V(torch.tensor([[t_min, 0.0, 0.0]], dtype=torch.float64)))
    box = (np.array([-0.3, -0.3, -0.3]), np.array([t_min + 0.2, 0.3, 0.3]))
    rep = largest_sublevel(V, field, box, global_route=False, time_limit=10, volume_boxes=500, guard_sos=True)
    assert any(n.startswith("guard by a sum-of-squares certificate (not proved)") for n in rep.notes)
    assert "guard_sos" not in rep.route_counts and rep.c < v_min, (rep.c, v_min)
