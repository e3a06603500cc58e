"""Proved critical points (:mod:`lyapcert.verify.core.critical`): Krawczyk's test turns a float
Newton iterate into a box holding exactly one zero of ``gradV``, where ``Vdot = 0``.

* a double well ``V = (x1^2 - 1)^2 + x2^2``: the zeros at ``(+-1, 0)`` and ``(0, 0)`` are proved
  in boxes that hold them; at points that are not critical (sampled, not polished) the test
  never succeeds, however small ``|gradV|`` is made by scaling;
* certify on SOS with a planted second minimum (its field's ``Vdot`` is 0 there, never a float
  counterexample) says "not certified" with the proved zero, inside the box around the planted
  minimum; on a correct certificate stopped early by its budget it claims none.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.dynamics import StableDynamics
from lyapcert.energies import make
from lyapcert.verify import certify
from lyapcert.verify.core.critical import CriticalPointProver
from tests.energies.test_wsaqf_sos import SPURIOUS_B, planted_sos


def _double_well(scale: float = 1.0) -> CriticalPointProver:
    x = ca.SX.sym("x", 2)
    return CriticalPointProver.build(scale * ((x[0] ** 2 - 1) ** 2 + x[1] ** 2), x)


@pytest.mark.parametrize("zero", [(1.0, 0.0), (-1.0, 0.0), (0.0, 0.0)])
def test_the_zeros_of_a_double_well_are_proved_in_boxes_that_hold_them(zero):
    prover = _double_well()
    xt = prover.polish(np.array(zero) + np.array([0.03, -0.02]))
    box = prover.krawczyk(xt)
    assert box is not None
    assert np.all(box[0] <= zero) and np.all(np.array(zero) <= box[1])


@settings(max_examples=40, deadline=None)
@given(x1=st.floats(-2, 2), x2=st.floats(-2, 2), log_scale=st.floats(-14, 0))
def test_no_zero_is_claimed_where_there_is_none(x1, x2, log_scale):
    """A box the test accepts must hold a zero: (+-1, 0) or (0, 0); with ``V`` scaled by up to
    1e-14, ``|gradV|`` at the sampled point is as small as at a float critical point."""
    prover = _double_well(10.0**log_scale)
    box = prover.krawczyk(np.array([x1, x2]))
    if box is not None:
        zeros = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]])
        assert np.any(np.all((box[0] <= zeros) & (zeros <= box[1]), axis=1))


@settings(max_examples=40, deadline=None)
@given(x1=st.floats(-3, 3), x2=st.floats(-3, 3), log_scale=st.floats(-14, 0))
def test_a_gradient_without_zeros_gets_no_box(x1, x2, log_scale):
    """``V = x1 + x1^3 / 3 + x2^2``: ``dV/dx1 = 1 + x1^2 >= 1``, so no box holds a zero."""
    x = ca.SX.sym("x", 2)
    prover = CriticalPointProver.build(10.0**log_scale * (x[0] + x[0] ** 3 / 3 + x[1] ** 2), x)
    assert prover.krawczyk(np.array([x1, x2])) is None


def test_certify_refutes_a_second_minimum_that_no_sample_hits():
    torch.manual_seed(0)
    V = planted_sos(2).double()
    field = StableDynamics(V, hidden=[8, 8]).double()
    disc = math.sqrt(9 * SPURIOUS_B**2 - 32)
    t_min = (3 * SPURIOUS_B + disc) / 8
    box = (-1.5 * np.ones(2), 1.5 * np.ones(2))
    rep = certify(V, field, domain=box, r_min=0.05, global_route=False, time_limit=6)
    assert not rep.certified and "Krawczyk" in rep.verdict
    holds = [np.all(np.array(c.box_lo) <= [t_min, 0.0]) and np.all([t_min, 0.0] <= np.array(c.box_hi))
             for c in rep.critical_points]
    assert any(holds), rep.critical_points
    assert all(abs(c.V) > 0 for c in rep.critical_points)
    again = type(rep).from_json(rep.to_json())
    assert again.critical_points == rep.critical_points


def test_a_correct_certificate_stopped_early_claims_no_critical_point():
    torch.manual_seed(1)
    V = make("qf", 3).double()
    field = StableDynamics(V, hidden=[8, 8]).double()
    box = (-np.ones(3), np.ones(3))
    rep = certify(V, field, domain=box, r_min=0.05, global_route=False, max_boxes=300)
    assert not rep.certified and rep.n_open > 0
    assert rep.critical_points == []
