"""The softplus of the torch models and of their CasADi twins is one formula.

torch's built-in ``softplus`` returns ``z`` itself above 20, ``~2e-9`` below the exact value;
the twins compute the exact value. lyapcert's torch side uses the twins' formula, so a model
whose pre-activations exceed 20 still equals its twin to float64 rounding.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.energies import make
from lyapcert.nets import MLP, casadi_activation, softplus


@settings(max_examples=50, deadline=None)
@given(z=st.floats(-700.0, 700.0))
def test_softplus_equals_its_casadi_twin_on_both_sides_of_20(z):
    x = ca.SX.sym("z")
    twin = float(ca.Function("s", [x], [casadi_activation("softplus", x)])(z))
    assert float(softplus(torch.tensor([z], dtype=torch.float64))[0]) == pytest.approx(twin, rel=1e-15, abs=1e-300)


def test_torchs_builtin_softplus_is_the_one_that_jumps_at_20():
    z = torch.tensor([25.0], dtype=torch.float64)
    exact = 25.0 + np.log1p(np.exp(-25.0))
    assert float(torch.nn.functional.softplus(z)[0]) == 25.0 != exact  # the jump this module avoids
    assert float(softplus(z)[0]) == pytest.approx(exact, rel=1e-16)


@pytest.mark.parametrize("z", [20.5, 21.0, 23.0, 26.0])
def test_a_softplus_network_with_a_pre_activation_above_20_equals_its_twin(z):
    """One hidden unit whose pre-activation is ``z``: the output is softplus(z) itself, so a
    torch side with torch's jump at 20 would differ from the twin by exp(-z) / z (3.6e-11 at 21)."""
    net = MLP(1, [1], 1, "softplus", torch.float64)
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.ones_like(p) if p.ndim == 2 else torch.zeros_like(p))
    x = ca.SX.sym("x", 1)
    twin = float(ca.Function("n", [x], [net.casadi(x)])(z))
    with torch.no_grad():
        got = float(net(torch.tensor([[z]], dtype=torch.float64))[0, 0])
    assert got == pytest.approx(twin, rel=1e-15) and got == pytest.approx(z + np.log1p(np.exp(-z)), rel=1e-15)


@pytest.mark.parametrize("raw", [20.5, 21.0, 23.0])
def test_refs_beta_map_equals_its_twin_above_20(raw):
    from lyapcert.energies.ref import SOFTPLUS_BETA

    r = ca.SX.sym("r")
    twin = float(ca.Function("b", [r], [SOFTPLUS_BETA.casadi(r)])(raw))
    assert float(SOFTPLUS_BETA.value(torch.tensor([raw], dtype=torch.float64))[0]) == pytest.approx(twin, rel=1e-15)


def test_ref_still_equals_its_twin_with_its_raw_outputs_near_21():
    torch.manual_seed(1)
    energy = make("ref", 2)
    with torch.no_grad():
        energy.direction_nets.biases[-1].add_(21.0)
    X = torch.randn(100, 2, dtype=torch.float64)
    x = ca.SX.sym("x", 2)
    twin = ca.Function("V", [x], [energy.to_casadi(x)])
    got = np.array([float(twin(row)) for row in X.numpy()])
    np.testing.assert_allclose(got, energy(X).detach().numpy(), rtol=1e-13)
