"""Propositions 1-3 of the paper for REF, over random weights, random points and n = 2, 3, 4.

The default REF (``beta = softplus(.)``) must satisfy them for every weight; the
paper-faithful REF (``beta`` free) must be shown to violate them for some weights.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from lyapcert.energies import make
from lyapcert.errors import InvalidInputError

from tests.helpers import random_energy, random_points, unit_directions

DIMS = (2, 3, 4)
seeds = st.integers(0, 2**20)
scales = st.floats(0.5, 2.5)


def plant_vanishing_lambda(V, radius: float) -> None:
    """Set REF's direction networks to constants ``omega = 1``, ``alpha = 1``, ``beta_raw = -radius``.

    Then ``lambda(r) = m tanh(r + beta(-radius))``: for the paper-faithful REF, ``beta = -radius``
    and ``lambda`` vanishes on the sphere ``|y| = radius``; for the default REF,
    ``beta = softplus(-radius) > 0`` and ``lambda > 0`` everywhere.
    """
    with torch.no_grad():
        w, b = V.direction_nets.weights[-1], V.direction_nets.biases[-1]
        w.zero_()
        b.zero_()
        b[2].fill_(-radius)


@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_prop1_positive_definite_and_radially_unbounded(dim, seed, scale):
    V = random_energy("ref", dim, seed, scale)
    assert V(torch.zeros(dim, dtype=torch.float64)).item() == 0.0
    x = random_points(dim, 300, seed, radius=5.0)
    assert torch.all(V(x) > 0)
    d = unit_directions(dim, 30, seed)
    # Along rays of y = f_R(x) V increases (Eq. 24); along straight rays of x it need not
    # (that is what the rotation is for), but it is unbounded: every far shell lies above
    # every value on the unit ball.
    t = torch.logspace(0, 6, 25, dtype=torch.float64)
    along_y = V.energy_of_y(t[:, None, None] * d[None])
    assert torch.all(along_y[1:] > along_y[:-1])
    along = V(t[:, None, None] * d[None])
    # V = lambda^2 |x|^2 with lambda increasing in r: growth like |x|^2 up to the directional
    # variation of lambda, far beyond any value on the unit ball.
    assert torch.all(along[-1] > 1e6 * V(random_points(dim, 300, seed, radius=1.0)).max())


@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_eq24_dV_dr_in_y_space_is_positive(dim, seed, scale):
    """``dV/dr_y = 2 lambda lambda' r^2 + 2 lambda^2 r > 0``, and in fact ``>= 2 V / r``."""
    V = random_energy("ref", dim, seed, scale)
    d = unit_directions(dim, 40, seed)
    r = torch.exp(torch.empty(40, dtype=torch.float64).uniform_(np.log(1e-4), np.log(10.0)))
    r.requires_grad_(True)
    v = V.energy_of_y(r[:, None] * d)
    (dv_dr,) = torch.autograd.grad(v.sum(), r)
    assert torch.all(dv_dr > 0)
    assert torch.all(dv_dr >= 2 * v.detach() / r.detach() * (1 - 1e-12))


@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_lambda_is_positive_for_every_radius(dim, seed, scale):
    V = random_energy("ref", dim, seed, scale)
    y = random_points(dim, 300, seed)
    y[:10] *= 1e-9
    assert torch.all(V.scale_factor(y) > 0)


@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_prop3_gradient_does_not_vanish_away_from_target(dim, seed, scale):
    V = random_energy("ref", dim, seed, scale)
    x = random_points(dim, 300, seed, radius=5.0)
    g = V.grad(x)
    # |grad_x V| >= (dV/dr_y) / |J_R| and dV/dr_y >= 2V/r: a margin, not only "nonzero".
    assert torch.all(g.norm(dim=-1) > 0)
    jac = torch.func.vmap(torch.func.jacrev(lambda p: V._rotate(p[None], inverse=False)[0]))(x)
    lower = 2 * V(x) / x.norm(dim=-1) / torch.linalg.matrix_norm(jac, ord=2)
    assert torch.all(g.norm(dim=-1) >= lower * (1 - 1e-9))


@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_rotation_is_invertible_norm_and_volume_preserving(dim, seed, scale):
    """``f_R^{-1}`` undoes Algorithm 1 step by step in reverse order; each step keeps
    ``r_s``, so ``|f_R(x)| = |x|``, and in polar coordinates a step is
    ``(r_s, phi) -> (r_s, phi - theta(r_s))``, so ``det J_R = 1``."""
    V = random_energy("ref", dim, seed, 3 * scale)
    x = random_points(dim, 100, seed, radius=4.0)
    y = V.rotation(x)
    assert torch.allclose(V.inverse_rotation(y), x, atol=1e-12, rtol=0)
    assert torch.allclose(V.rotation(V.inverse_rotation(x)), x, atol=1e-12, rtol=0)
    assert torch.allclose(y.norm(dim=-1), x.norm(dim=-1), rtol=1e-13, atol=0)
    jac = torch.func.vmap(torch.func.jacrev(lambda p: V._rotate(p[None], inverse=False)[0]))(x)
    assert torch.allclose(torch.linalg.det(jac), torch.ones(100, dtype=torch.float64), atol=1e-9)


@pytest.mark.parametrize("dim", DIMS)
def test_paper_faithful_ref_violates_propositions_1_and_3(dim):
    radius = 0.7
    V = make("ref_paper", dim)
    plant_vanishing_lambda(V, radius)
    d = unit_directions(dim, 10, seed=1)
    on_sphere = radius * d
    assert torch.allclose(V(on_sphere), torch.zeros(10, dtype=torch.float64), atol=1e-24)  # V = 0 at x != 0
    assert torch.all(V.grad(on_sphere).norm(dim=-1) < 1e-12)  # gradV = 0 at x != 0
    inner, outer = V(0.3 * d), V(0.6 * d)
    assert torch.all(outer < inner)  # V decreases outward along rays: not radially increasing in y
    # The same planted weights are harmless in the default variant.
    W = make("ref", dim)
    plant_vanishing_lambda(W, radius)
    assert torch.all(W(on_sphere) > 0) and torch.all(W.grad(on_sphere).norm(dim=-1) > 0.1)


def test_default_direction_at_the_target_gives_zero_value_and_gradient():
    V = random_energy("ref", 3, seed=2, weight_scale=2.0)
    for eps in (0.0, 1e-200, 1e-120):
        x = torch.full((1, 3), eps, dtype=torch.float64)
        v, g = V.value_and_grad(x)
        assert v.item() <= 1e-200 and torch.all(g.abs() <= 1e-99)


@pytest.mark.parametrize("name", ["ref", "ref_paper"])
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales, floor=st.floats(1e-3, 2.0))
def test_lambda_floor_bounds_V_below_and_keeps_the_twins_equal(name, dim, seed, scale, floor):
    """``lambda_min`` adds a constant to ``lambda``: for the default REF, ``V >= lambda_min^2 |x|^2``
    for every weight (the paper variant's ``lambda`` can still be negative); the closed-form
    gradient, autograd and the CasADi twin still agree, and the option survives save/load."""
    import casadi as ca

    from lyapcert.energies.registry import from_file_dict

    V = random_energy(name, dim, seed, weight_scale=scale, lambda_min=floor)
    x = random_points(dim, 64, seed)
    v, g = V.value_and_grad(x, method="closed_form")
    v_auto, g_auto = V.value_and_grad(x, method="autograd")
    assert torch.allclose(v, v_auto, rtol=1e-10, atol=1e-12) and torch.allclose(g, g_auto, rtol=1e-9, atol=1e-10)
    lam_plain = V.scale_factor(x) - floor
    if name == "ref":
        assert bool(torch.all(v >= floor**2 * (x * x).sum(-1) * (1 - 1e-12)))
    xs = ca.SX.sym("x", dim)
    fn = ca.Function("V", [xs], [V.to_casadi(xs)])
    v_ca = np.array(fn.map(x.shape[0])(x.numpy().T)).ravel()
    assert np.allclose(v_ca, v.detach().numpy(), rtol=1e-9, atol=1e-12)
    g_ca = np.array(ca.Function("g", [xs], [ca.gradient(V.to_casadi(xs), xs)]).map(x.shape[0])(x.numpy().T)).T
    assert np.allclose(g_ca, g.detach().numpy(), rtol=1e-8, atol=1e-10)
    W = from_file_dict(V.to_file_dict())
    assert W.lambda_min == floor and torch.equal(W(x), V(x).detach())
    assert lam_plain.shape == v.shape


def test_lambda_floor_must_be_a_nonnegative_number():
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(InvalidInputError, match="option 'lambda_min' of 'ref' expects a finite number >= 0, got"):
            make("ref", 2, lambda_min=bad)


@pytest.mark.parametrize("name", ["ref", "ref_paper"])
@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=scales)
def test_structural_gradient_norm_bound_holds(name, dim, seed, scale):
    """``|gradV| >= lb`` wherever ``cond >= 0`` (the certifier's Eq. 24 bound), and the
    default REF has ``cond = lambda > 0`` everywhere, so the bound always applies there."""
    import casadi as ca

    V = random_energy(name, dim, seed, scale)
    x = ca.SX.sym("x", dim, 1)
    F = ca.Function("lb", [x], V.gradient_norm_lower_bound_casadi(x))
    P = torch.cat([random_points(dim, 300, seed, radius=3.0), random_points(dim, 50, seed + 1, radius=1e-3)])
    lb, cond = (np.array(a).ravel() for a in F(P.numpy().T))
    gnorm = V.grad(P).norm(dim=-1).numpy()
    applies = cond >= 0
    assert np.all(lb[applies] <= gnorm[applies] * (1 + 1e-9) + 1e-300)
    assert np.all(lb >= 0)
    if name == "ref":
        assert np.all(cond > 0) and np.all(lb > 0)
