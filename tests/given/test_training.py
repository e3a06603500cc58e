"""The training of :mod:`lyapcert.given.training`: the plain network's forward-mode ``Wdot``.

* property: ``PlainNetwork.value_and_directional`` equals autograd's ``gradW . d`` for random
  widths, weights, points and directions, and its gradient in the weights equals the double
  backward's (the training loss is differentiated through it).
"""

from __future__ import annotations

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.given.training import PlainNetwork, v_and_vdot


def _autograd(model, X, F):
    x = X.clone().requires_grad_(True)
    v = model(x)
    (g,) = torch.autograd.grad(v.sum(), x, create_graph=True)
    return v, (g * F).sum(-1)


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    dim=st.integers(1, 4),
    hidden=st.lists(st.integers(1, 12), min_size=1, max_size=3),
    scale=st.sampled_from([0.1, 1.0, 5.0]),
)
def test_forward_mode_wdot_is_autograds(seed, dim, hidden, scale):
    torch.manual_seed(seed)
    model = PlainNetwork(dim, hidden, dtype=torch.float64)
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(scale)
    X, F = scale * torch.randn(64, dim, dtype=torch.float64), torch.randn(64, dim, dtype=torch.float64)
    v1, d1 = _autograd(model, X, F)
    v2, d2 = v_and_vdot(model, X, F)
    assert torch.allclose(v1, v2, rtol=1e-12, atol=1e-12) and torch.allclose(d1, d2, rtol=1e-10, atol=1e-10)
    g1 = torch.autograd.grad((d1**2).sum() + v1.sum(), list(model.parameters()))
    g2 = torch.autograd.grad((d2**2).sum() + v2.sum(), list(model.parameters()))
    for a, b in zip(g1, g2, strict=True):
        assert torch.allclose(a, b, rtol=1e-9, atol=1e-9)
