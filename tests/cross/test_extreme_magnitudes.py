"""No NaN, ever (issue #15): every family at every finite float64 input.

At any finite ``x`` -- magnitudes from ``1e-300`` to ``1.7e308``, any direction, coordinates of
mixed magnitudes -- ``V(x)`` and ``gradV(x)`` (autograd and, where declared, the closed
form) contain no NaN, ``V >= 0``, and ``V`` is finite or ``+inf``. Far out, along a ray, a
radially unbounded ``V`` increases until it overflows to ``+inf``. Where a family evaluates
far inputs in scaled arithmetic (beyond ``far_threshold``), that form agrees with the
ordinary one, and the two meet without a jump at the threshold.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from lyapcert.energies import family, make, names
from lyapcert.errors import InvalidInputError

from tests.helpers import random_energy, random_points, unit_directions

FAMILIES = names()
DIMS = (2, 3)
UNBOUNDED = [n for n in FAMILIES if family(n).properties.radially_unbounded]
INCREASING = [n for n in FAMILIES if family(n).properties.radially_increasing]
MAX = float(np.finfo(np.float64).max)
FAST = settings(max_examples=10, deadline=None)


def methods(V) -> tuple[str, ...]:
    return ("autograd", "closed_form") if V.has_closed_form_grad else ("autograd",)


def extreme_points(dim: int, n: int, seed: int) -> torch.Tensor:
    """``n`` points: half along random directions at one magnitude ``10^L`` each, half with
    every coordinate of its own magnitude and sign; ``L`` uniform in ``[-300, 308.2]``, and a
    coordinate set to exactly 0 with probability 1/5 (axis-aligned and planar points)."""
    rng = np.random.default_rng(seed)
    half = n // 2
    d = rng.normal(size=(half, dim))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ray = d * 10.0 ** rng.uniform(-300, 308.2, size=(half, 1))
    mixed = rng.choice([-1.0, 1.0], size=(n - half, dim)) * 10.0 ** rng.uniform(-300, 308.2, size=(n - half, dim))
    x = np.concatenate([ray, mixed])
    x[rng.random(x.shape) < 0.2] = 0.0
    return torch.as_tensor(x, dtype=torch.float64)


def assert_no_nan(V, x: torch.Tensor, where: str = "") -> None:
    """``V`` and ``gradV`` (every gradient method) at ``x``: no NaN, ``V >= 0``, ``V`` finite or ``+inf``."""
    v_forward = V(x)
    for method in methods(V):
        v, g = V.value_and_grad(x, method=method)
        bad = torch.isnan(v) | torch.isnan(g).any(-1)
        assert not bad.any(), f"{where} NaN ({method}) at x = {x[bad][:3].tolist()}"
        assert torch.all(v >= 0), f"{where} V < 0 ({method}) at x = {x[v < 0][:3].tolist()}"
        assert torch.all(torch.isfinite(v) | (v == math.inf))
        assert torch.equal(v, v_forward) or torch.allclose(v, v_forward, rtol=1e-12, atol=0, equal_nan=False)


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
@FAST
@given(seed=st.integers(0, 2**20), scale=st.floats(0.5, 2.0), points=st.integers(0, 2**20))
def test_no_nan_at_any_finite_input(name, dim, seed, scale, points):
    V = random_energy(name, dim, seed, scale)
    assert_no_nan(V, extreme_points(dim, 32, points))


@pytest.mark.parametrize("name", UNBOUNDED)
@pytest.mark.parametrize("dim", DIMS)
@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 2**20), scale=st.floats(0.5, 2.0))
def test_far_out_v_increases_along_rays_until_it_overflows(name, dim, seed, scale):
    V = random_energy(name, dim, seed, scale)
    d = unit_directions(dim, 4, seed)
    t = 10.0 ** torch.arange(20, 309, 3, dtype=torch.float64)
    v = V(t[:, None, None] * d[None])  # (T, D)
    step_ok = (v[1:] > v[:-1]) | (v[1:] == math.inf)
    assert step_ok.all(), f"V does not increase along a ray at |x| = {t[1:][~step_ok.all(1)][:3].tolist()}"
    assert torch.all(v[-1] == math.inf), "V(1e308 d) is finite"


@pytest.mark.parametrize("name", INCREASING)
@pytest.mark.parametrize("dim", DIMS)
def test_far_out_the_gradient_points_outward(name, dim):
    """For radially increasing families ``gradV . x > 0``: checked on the sign pattern where
    ``gradV`` overflows, on the scaled vector where it is finite."""
    V = random_energy(name, dim, seed=3, weight_scale=1.5)
    d = unit_directions(dim, 16, seed=4)
    for r in (1e100, 1e160, 1e250, 1e307):
        for method in methods(V):
            g = V.grad(r * d, method=method)
            big = torch.isinf(g).any(-1, keepdim=True)
            unit = torch.where(big, torch.where(torch.isinf(g), torch.sign(g), 0.0), g / g.abs().amax(-1, keepdim=True))
            assert torch.all((unit * d).sum(-1) > 0), f"gradV . x <= 0 at |x| = {r} ({method})"


# ----------------------------------------------------------------------------- regressions


@pytest.mark.parametrize("name", ["ref", "sos"])
@pytest.mark.parametrize("radius", [1e154, 1e300])
def test_ref_and_sos_far_out_regression(name, radius):
    """``make("ref", 2)`` and ``make("sos", 2)`` returned NaN ``V`` and ``gradV`` at ``|x| = 1e300``
    (REF already at ``1e154``): ``r = r^2 rsqrt(r^2)`` was ``inf * 0``; the monomials
    overflowed into ``inf * 0`` and ``inf - inf`` in ``m Q``."""
    torch.manual_seed(0)
    V = make(name, 2)
    x = radius * unit_directions(2, 32, seed=1)
    assert_no_nan(V, x, f"{name} at {radius:g}:")
    v = V(x)
    if radius == 1e300:
        assert torch.all(v == math.inf)
    else:
        assert torch.all(v > 1e300)


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
def test_largest_floats_on_one_axis_and_mixed_with_tiny(name, dim):
    torch.manual_seed(0)
    V = make(name, dim)
    rows = []
    for axis in range(dim):
        for value in (1.7e308, -1.7e308, MAX, -MAX):
            x = [0.0] * dim
            x[axis] = value
            rows.append(x)
            rows.append([value if i == axis else 1e-300 * (-1) ** i for i in range(dim)])
    rows.append([1.7e308] * dim)
    rows.append([1.7e308 * (-1) ** i for i in range(dim)])
    x = torch.tensor(rows, dtype=torch.float64)
    assert_no_nan(V, x)
    assert torch.all(V(x) == math.inf)
    if name in INCREASING:  # with these weights the gradient along the largest coordinate points outward
        rows, axis = torch.arange(x.shape[0]), x.abs().argmax(-1)
        for method in methods(V):
            assert torch.all(torch.sign(V.grad(x, method=method)[rows, axis]) == torch.sign(x[rows, axis])), method


def test_qf_with_large_off_diagonal_no_longer_gives_inf_minus_inf():
    """``P = [[2, -1.9], [-1.9, 2]]`` at ``x = (1.7e308, 1.7e308)``: ``P x`` was
    ``inf - inf``, although ``P x = 0.1 x`` is finite."""
    V = make("qf", 2)
    with torch.no_grad():
        V.set_gram_matrix(np.array([[2.0, -1.9], [-1.9, 2.0]]))
    x = torch.tensor([[1.7e308, 1.7e308]], dtype=torch.float64)
    for method in methods(V):
        v, g = V.value_and_grad(x, method=method)
        assert v.item() == math.inf
        assert torch.allclose(g, 2 * 0.1 * x, rtol=1e-9), (method, g)


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
def test_finite_at_and_next_to_the_target(name, dim):
    V = random_energy(name, dim, seed=5, weight_scale=1.3)
    d = unit_directions(dim, 16, seed=6)
    x = torch.cat([torch.zeros(1, dim, dtype=torch.float64), *(r * d for r in (1e-300, 1e-200, 1e-162, 1e-100, 1e-50))])
    for method in methods(V):
        v, g = V.value_and_grad(x, method=method)
        assert torch.isfinite(v).all() and torch.isfinite(g).all() and torch.all(v >= 0)


@pytest.mark.parametrize("activation", ["relu", "softplus", "silu"])
def test_ref_with_an_unbounded_rotation_activation_never_returns_nan(activation):
    """With an unbounded activation the rotation angle can overflow (there is no direction to
    evaluate ``lambda`` at); the input is then refused, saying what was expected and got."""
    V = random_energy("ref", 3, seed=2, weight_scale=2.0, activation=activation)
    for x in extreme_points(3, 64, seed=8):
        try:
            assert_no_nan(V, x[None])
        except InvalidInputError as err:
            assert "expected" in str(err) and "got" in str(err), str(err)


# ----------------------------------------------------------------------------- the scaled far form


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
def test_the_far_form_equals_the_ordinary_form_on_ordinary_inputs(name, dim):
    V = random_energy(name, dim, seed=9, weight_scale=1.4)
    x = random_points(dim, 64, seed=10, radius=30.0)
    v, g = V.value_and_grad(x, method="closed_form" if V.has_closed_form_grad else "autograd")
    vf, gf = V.far_value_and_grad(x)
    assert torch.allclose(vf, v, rtol=1e-11, atol=0)
    scale = g.abs().amax(-1, keepdim=True)
    assert torch.all((gf - g).abs() <= 1e-10 * scale)


@pytest.mark.parametrize("name", FAMILIES)
@pytest.mark.parametrize("dim", DIMS)
def test_no_jump_at_the_far_threshold(name, dim):
    V = random_energy(name, dim, seed=12, weight_scale=1.2)
    d = unit_directions(dim, 16, seed=13)
    d = d / d.abs().amax(-1, keepdim=True)  # max |x_i| is exactly the radius below
    T = V.far_threshold
    inside, outside = T * d, (T * (1 + 2.0**-40)) * d
    for method in methods(V):
        (vi, gi), (vo, go) = V.value_and_grad(inside, method=method), V.value_and_grad(outside, method=method)
        assert torch.allclose(vo, vi, rtol=1e-9, atol=0), method
        scale = gi.abs().amax(-1, keepdim=True)
        assert torch.all((go - gi).abs() <= 1e-8 * scale), method


def test_far_inputs_keep_the_ordinary_rows_of_a_batch_bit_exact():
    V = random_energy("ref", 2, seed=14, weight_scale=1.1)
    x = random_points(2, 20, seed=15)
    far = torch.cat([x, torch.tensor([[1e300, -2e300]], dtype=torch.float64)])
    assert torch.equal(V(far)[:20], V(x))
    assert torch.equal(V.grad(far)[:20], V.grad(x))
    assert torch.equal(V.grad(far, method="closed_form")[:20], V.grad(x, method="closed_form"))


def test_far_value_and_grad_refuses_the_target():
    with pytest.raises(InvalidInputError, match="expected .* got"):
        make("qf", 2).far_value_and_grad(torch.zeros(3, 2, dtype=torch.float64))


# ------------------------------------------------------------------ the verifiers' boxes


@pytest.mark.parametrize("name", FAMILIES)
def test_the_verifiers_see_no_nan_up_to_their_box_limit_and_refuse_beyond_it(name):
    """The audit's searches evaluate the ordinary formulas (the CasADi twin, which has no far
    form): up to ``magnitude_limit`` nothing is non-finite; beyond it the box is refused."""
    from lyapcert.dynamics import StableDynamics
    from lyapcert.verify import audit, certify
    from lyapcert.verify.core.domain import magnitude_limit

    torch.manual_seed(0)
    energy = make(name, 2)
    model = StableDynamics(energy, hidden=(8,))
    limit = magnitude_limit(energy)
    assert 1e20 < limit < math.sqrt(energy.far_threshold)
    box = (-0.99 * limit * np.ones(2), 0.99 * limit * np.ones(2))
    report = audit(energy, model, domain=box, budget=100)
    assert report.results["finite"].n_counterexamples == 0 and report.results["finite"].grid_violations == 0
    for verify in (audit, certify):
        with pytest.raises(InvalidInputError, match=r"the domain reaches max_i \|x_i\| = .*, beyond .*certify_global"):
            verify(energy, model, domain=(-2 * limit * np.ones(2), np.ones(2)))
