"""Regression tests for the soundness gaps found by red-teaming ``certify`` (issue 13).

Each builds the input that made the certificate lie and asserts that it no longer does.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import torch

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.energies.qf import QuadraticEnergy
from lyapcert.errors import InvalidInputError
from lyapcert.verify import Box, certify
from lyapcert.verify.core.boxes import Boxes
from lyapcert.verify.core.norms import box_far_norm, outside_ball, row_norms


def sx(n=2):
    return ca.SX.sym("x", n)


def negative_V_and_outward_f(n=2):
    x = sx(n)
    return ca.Function("V", [x], [-ca.dot(x, x) - 1]), ca.Function("f", [x], [x])


# ------------------------------------------------------------------ 1. ball test underflow
@pytest.mark.parametrize("scale", [1e-170, 1.4e-160, 1e-300])
def test_tiny_boxes_are_not_counted_inside_a_tinier_ball(scale):
    V, f = negative_V_and_outward_f()
    rep = certify(V, f, domain=([-scale, -scale], [scale, scale]), r_min=scale * 1e-30 if scale > 1e-280 else 1e-310,
                  max_boxes=2000, time_limit=10)
    assert not rep.certified
    assert rep.n_counterexamples > 0


def test_scaled_norms_do_not_underflow_or_overflow():
    A = np.array([[3e-170, 4e-170], [3e300, 4e300], [0.0, 0.0]])
    assert np.allclose(row_norms(A), [5e-170, 5e300, 0.0], rtol=1e-14, atol=0)
    b = Boxes.domain(np.array([1e-170, 1e-170]), np.array([2e-170, 2e-170]), 1)
    assert not b.inside_ball(1e-200)[0]
    assert b.inside_ball(1e-160)[0]
    assert box_far_norm(np.array([[-6e307] * 3]), np.array([[6e307] * 3]))[0] < np.inf
    assert outside_ball(np.array([[1e-170, 0.0]]), 5e-171)[0]


def test_default_r_min_is_finite_for_huge_boxes_and_bisection_does_not_overflow():
    x = sx(3)
    V = ca.Function("V", [x], [ca.dot(x, x)])
    rep = certify(V, None, domain=([-6e307] * 3, [6e307] * 3), max_boxes=64, time_limit=5)
    assert 0 < rep.r_min < np.inf
    rep = certify(V, None, domain=([-1.7e308] * 3, [1.7e308] * 3), max_boxes=64, time_limit=5)
    assert np.isfinite(rep.r_min)


# ------------------------------------------------------------------ 2. MX input and SX simplification
def test_an_mx_energy_that_is_nan_on_half_the_box_is_not_certified():
    x = ca.MX.sym("x", 2)
    V = ca.Function("V", [x], [ca.log(x[0]) - ca.log(x[0]) + ca.dot(x, x)])  # NaN where x0 <= 0
    rep = certify(V, None, domain=([-1, 0.1], [1, 1]), max_boxes=4000, time_limit=10)
    assert not rep.certified


def test_an_mx_energy_with_infinite_weights_is_not_certified():
    x = ca.MX.sym("x", 2)
    V = ca.Function("V", [x], [x[0] * np.inf - x[0] * np.inf + ca.dot(x, x)])  # NaN everywhere
    rep = certify(V, None, domain=([0.1, 0.1], [1, 1]), max_boxes=4000, time_limit=10)
    assert not rep.certified


@pytest.mark.parametrize("expr", ["sqrt", "ratio"])
def test_simplifiable_terms_keep_their_domain(expr):
    x = ca.MX.sym("x", 2)
    term = ca.sqrt(x[0]) * ca.sqrt(x[0]) if expr == "sqrt" else (x[0] * x[1]) / (x[0] * x[1])
    V = ca.Function("V", [x], [term + ca.dot(x, x) + 1])
    rep = certify(V, None, domain=Box(lo=[-1, 0.5], hi=[-0.5, 1]), max_boxes=2000, time_limit=10)  # x0 < 0: sqrt is NaN
    if expr == "sqrt":
        assert not rep.certified
    else:
        assert rep.certified  # x0 x1 != 0 on this box: the ratio is 1 there, and is proved as such


# ------------------------------------------------------------------ 3. the twin must be the model
def model(seed=0, **options):
    torch.manual_seed(seed)
    return StableDynamics(make("qf", 2), hidden=(16, 16), **options)


BOX = ([0.2, 0.2], [1.0, 1.0])  # excludes the origin: no box stays open near the target


def test_nan_network_weights_are_refused():
    m = model()
    with torch.no_grad():
        m.net.layers[-1].bias[0] = float("nan")
    with pytest.raises(InvalidInputError, match="non-finite weights"):
        certify(m.energy, m, domain=BOX)


def test_a_forward_hook_that_flips_the_field_is_not_certified():
    m = model()
    handle = m.register_forward_hook(lambda mod, inp, out: -out)
    try:
        rep = certify(m.energy, m, domain=BOX, time_limit=10)
        assert rep.settings["route_used"] == "direct"
        assert rep.verdict.startswith("not certified: twin mismatch: f")
    finally:
        handle.remove()
    assert certify(m.energy, m, domain=BOX).certified  # the same model without the hook is


def test_forward_replaced_on_the_instance_is_not_certified():
    m = model()
    original = m.forward
    m.forward = lambda x, create_graph=False: -original(x)
    rep = certify(m.energy, m, domain=BOX, time_limit=10)
    assert rep.settings["route_used"] == "direct"
    assert "twin mismatch" in rep.verdict


class WrongGradient(QuadraticEnergy):
    """A closed-form gradient that is wrong (the torch field uses it; the twin does not)."""

    def _energy_and_grad(self, x):
        v, g = super()._energy_and_grad(x)
        return v, -g


class WrongTwin(QuadraticEnergy):
    """torch V = -x'Px, CasADi twin +x'Px."""

    def _energy(self, x):
        return -super()._energy(x)

    def _energy_and_grad(self, x):
        v, g = super()._energy_and_grad(x)
        return -v, -g


@pytest.mark.parametrize("cls,quantity", [(WrongGradient, "gradV"), (WrongTwin, "V")])
def test_an_energy_whose_torch_form_differs_from_its_twin_is_not_certified(cls, quantity):
    torch.manual_seed(0)
    m = StableDynamics(cls(2), hidden=(16, 16))
    rep = certify(m.energy, m, domain=BOX, time_limit=10)
    assert not rep.certified
    assert "twin mismatch" in rep.verdict


# ------------------------------------------------------------------ 4. real arithmetic vs float64
def test_rho_below_float64_rounding_does_not_take_eq9():
    m = model(rho_scale=3e-16)
    rep = certify(m.energy, m, domain=BOX, time_limit=5)
    assert rep.settings["route_used"] == "direct"
    assert any("float64 rounding" in n for n in rep.notes)
    with pytest.raises(InvalidInputError, match="float64"):
        certify(m.energy, m, domain=BOX, route="eq9")


def test_the_float64_margin_is_stated():
    m = model()
    rep = certify(m.energy, m, domain=BOX)
    assert rep.certified
    assert any(n.startswith("float64 margin") for n in rep.notes)


# ------------------------------------------------------------------ the fuzzers that found the gaps
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(exponent=st.integers(-300, 300), offset=st.floats(-2.0, 2.0), seed=st.integers(0, 2**16))
def test_random_certificates_hold_at_random_points_at_every_scale(exponent, offset, seed):
    """A bowl around a random centre ``c``, shifted by ``offset``, on a box of half-width
    ``s = 10^exponent`` from 1e-300 to 1e300: whatever certify says, a certified box must
    hold at every sampled point outside the ball, and ``V(c) < 0`` outside the ball must
    never be certified."""
    s = 10.0**exponent
    rng = np.random.default_rng(seed)
    c = rng.uniform(-0.5, 0.5, size=2) * s
    x = sx()
    d = x - ca.DM(c)
    V = ca.Function("V", [x], [ca.dot(d, d) / (s * s) + offset])
    f = ca.Function("f", [x], [-(x - ca.DM(c))])
    rep = certify(V, f, domain=([-s, -s], [s, s]), max_boxes=500, time_limit=5, seed=seed)
    if rep.certified:
        P = rng.uniform(-s, s, size=(2000, 2))
        P = P[row_norms(P) >= rep.r_min]
        d = (P - c) / s
        v = np.sum(d * d, axis=1) + offset
        vdot = 2 * np.sum(d * -(P - c), axis=1) / s
        assert np.all(v > 0) and np.all(vdot < 0)
    if offset < 0 and row_norms(c[None, :])[0] > rep.r_min:
        assert not rep.certified  # V(c) = offset < 0 at a point outside the ball
