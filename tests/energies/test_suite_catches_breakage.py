"""The shared energy suite must fail on a deliberately broken family.

Two broken variants of QF are registered for the duration of a test: one whose ``P`` can be
indefinite while it still *claims* positive definiteness and radial increase, and one whose
CasADi twin is not built from the same weights. The shared suite's own check functions are
then run on them and must raise.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import pytest
import torch

from lyapcert.energies import QuadraticEnergy
from lyapcert.energies import registry
from lyapcert.energies.base import numpy_weights

from tests.energies import test_families as suite


class IndefiniteQF(QuadraticEnergy):
    """Claims QF's properties, but ``P = L L^T - 0.5 I`` is indefinite for small ``L``."""

    @property
    def P(self) -> torch.Tensor:
        L = torch.tril(self.L)
        return L @ L.T - 0.5 * torch.eye(self.dim, dtype=L.dtype)


class MismatchedTwinQF(QuadraticEnergy):
    """A CasADi twin that is off by 1e-6 relative: torch and CasADi disagree."""

    def _casadi(self, x: Any) -> Any:
        return ca.bilin(ca.DM(numpy_weights(self.P) * (1 + 1e-6)), x, x)


@pytest.fixture
def registered():
    added = []

    def add(name, cls):
        registry.register(name)(cls)
        added.append(name)
        return name

    yield add
    for name in added:
        registry._FAMILIES.pop(name, None)


def test_an_indefinite_energy_that_claims_positivity_fails_the_suite(registered):
    name = registered("broken_indefinite_qf", IndefiniteQF)
    with pytest.raises(AssertionError):
        suite.test_zero_at_target_and_positive_elsewhere(name=name, dim=2)
    with pytest.raises(AssertionError):
        suite.test_declared_radially_increasing(name=name, dim=2)
    # and the honest family passes the same checks
    suite.test_zero_at_target_and_positive_elsewhere(name="qf", dim=2)
    suite.test_declared_radially_increasing(name="qf", dim=2)


def test_a_casadi_twin_from_other_weights_fails_the_suite(registered):
    name = registered("broken_twin_qf", MismatchedTwinQF)
    with pytest.raises(AssertionError):
        suite.test_torch_and_casadi_agree(name=name, dim=3)
    suite.test_torch_and_casadi_agree(name="qf", dim=3)
