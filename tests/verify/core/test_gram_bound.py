"""The Gram-form bound of SOS (:meth:`~lyapcert.energies.sos.SOSEnergy.gram_lower_bound_casadi`,
:meth:`~lyapcert.verify.core.bounds.Bounders.gram_lower`): ``V(x) >= 2 (Q m(c))^T m(x) -
m(c)^T Q m(c)`` for a positive semidefinite ``Q``.

* property: below ``V`` at random points for random weights and centres, equal at the centre;
  its box bound below ``V`` sampled in random boxes, and above the plain enclosure on some;
* planted (premise): with an indefinite ``Q`` the same expression exceeds ``V`` somewhere, and
  ``declares_gram_bound`` refuses that energy and a subclass.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.energies import make
from lyapcert.energies.sos import SOSEnergy
from lyapcert.verify.core.bounds import Bounders
from lyapcert.verify.core.problem import Problem
from lyapcert.verify.globally.families import declares_gram_bound
from tests.helpers import random_energy
from tests.verify.core.test_tangent import _random_boxes, _sampled_min


def _gram_function(energy) -> ca.Function:
    x, c = ca.SX.sym("x", energy.dim), ca.SX.sym("c", energy.dim)
    return ca.Function("L", [x, c], [energy.gram_lower_bound_casadi(x, c)])


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), dim=st.integers(2, 5), degree=st.integers(1, 3))
def test_the_gram_bound_is_below_v_everywhere(seed, dim, degree):
    energy = random_energy("sos", dim, seed, weight_scale=2.0, degree=degree).double()
    assert declares_gram_bound(energy)
    L = _gram_function(energy)
    rng = np.random.default_rng(seed)
    X, C = rng.normal(size=(200, dim)), rng.normal(size=(200, dim))
    with torch.no_grad():
        V = energy(torch.as_tensor(X)).numpy()
        Vc = energy(torch.as_tensor(C)).numpy()
    bound = np.array(L(X.T, C.T)).ravel()
    assert np.all(bound <= V + 1e-9 * (1 + np.abs(V)))
    assert np.allclose(np.array(L(C.T, C.T)).ravel(), Vc, rtol=1e-9, atol=1e-12)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), dim=st.integers(2, 6))
def test_the_gram_box_bound_is_below_sampled_v_and_tighter(seed, dim):
    energy = random_energy("sos", dim, seed).double()
    prob = Problem(energy, None)
    plain = Bounders.build(prob, None, False, True, False, True, value=True)[0]
    gram = Bounders.build(prob, None, False, True, False, True, value=True, gram=True)[0]
    lo, hi = _random_boxes(np.random.default_rng(seed), dim, 64, 1.0)
    g = gram.gram_lower(lo, hi)
    assert np.all(g <= _sampled_min(energy, lo, hi, seed=seed))
    v_plain, _ = plain.value_bounds(lo, hi)
    v_gram, _ = gram.value_bounds(lo, hi)
    assert np.all(v_gram >= v_plain) and np.count_nonzero(v_gram > v_plain) >= 8


class _IndefiniteSOS(SOSEnergy):
    """SOS with ``Q = I - 1.5 e_1 e_1^T`` (indefinite): not an energy lyapcert builds."""

    @property
    def Q(self) -> torch.Tensor:
        Q = torch.eye(self.size, dtype=self.L.dtype)
        Q[0, 0] = -0.5
        return Q


def test_an_indefinite_gram_matrix_breaks_the_bound_and_is_refused():
    energy = _IndefiniteSOS(2).double()
    assert not declares_gram_bound(energy)
    assert not declares_gram_bound(type("Sub", (SOSEnergy,), {})(2))
    L = _gram_function(energy)
    rng = np.random.default_rng(0)
    X, C = rng.normal(size=(500, 2)), rng.normal(size=(500, 2))
    with torch.no_grad():
        V = energy(torch.as_tensor(X)).numpy()
    assert np.any(np.array(L(X.T, C.T)).ravel() > V + 1e-6)
    broken = make("sos", 2).double()
    with torch.no_grad():
        broken.L.zero_()
        broken.L[0, 0] = 1e9  # Q = L L^T + eps I: eps lost in float64 beside 1e18
    assert not declares_gram_bound(broken)


class _SkewSOS(SOSEnergy):
    """SOS with ``Q = I + 3 K``, ``K`` antisymmetric: ``m^T Q m = |m|^2`` (only the symmetric
    part counts), a Gram matrix that is not symmetric as stored."""

    @property
    def Q(self) -> torch.Tensor:
        n = self.size
        K = torch.triu(torch.ones(n, n, dtype=self.L.dtype), 1)
        return torch.eye(n, dtype=self.L.dtype) + 3.0 * (K - K.T)


def test_the_bound_uses_the_symmetric_part_of_the_gram_matrix():
    energy = _SkewSOS(2).double()
    L = _gram_function(energy)
    rng = np.random.default_rng(1)
    X, C = rng.normal(size=(500, 2)), rng.normal(size=(500, 2))
    with torch.no_grad():
        V = energy(torch.as_tensor(X)).numpy()
    assert np.all(np.array(L(X.T, C.T)).ravel() <= V + 1e-9 * (1 + np.abs(V)))
