"""ICNN (Manek & Kolter 2019) and NEUM (Jin et al. 2024): guarantees under *arbitrary* raw weights.

The shared suite (test_energy_families.py) covers both families once they are registered in
``lyapcert.energies``; here the constraints built into their parametrisations are checked
directly, with raw parameters of any sign and size, and negative controls (deliberately
broken subclasses) show that the checks can fail.
"""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from lyapcert.energies import load_energy, make
from lyapcert.energies.icnn import ICNNEnergy, smoothed_relu, smoothed_relu_derivative, softplus
from lyapcert.energies.neum import NEUMEnergy
from lyapcert.errors import InvalidInputError

from tests.helpers import random_points, unit_directions

seeds = st.integers(0, 2**20)
DIMS = (2, 3)


def set_raw_weights(V, seed: int, scale: float, shift: float = 0.0) -> None:
    """Overwrite every parameter with ``shift + scale * N(0, 1)`` (raw values of any sign)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in V.parameters():
            p.copy_(shift + scale * torch.randn(p.shape, dtype=p.dtype, generator=gen))


def ray_violations(V, dim: int, seed: int, n_dirs: int = 20, t_max: float = 4.0, steps: int = 600) -> int:
    """Number of grid steps along rays ``t d`` (t in [1e-4, t_max]) where ``V`` fails to increase,
    plus the points where the radial slope ``gradV . d`` is not positive."""
    d = unit_directions(dim, n_dirs, seed)
    t = torch.linspace(1e-4, t_max, steps, dtype=torch.float64)
    rays = t[:, None, None] * d[None]
    values = V(rays)
    slope = (V.grad(rays) * d[None]).sum(-1)
    return int((values[1:] <= values[:-1]).sum()) + int((slope <= 0).sum())


def assert_exact_zero_at_target(V, dim: int) -> None:
    zero = torch.zeros(1, dim, dtype=torch.float64)
    for method in ("autograd", "closed_form"):
        v, g = V.value_and_grad(zero, method=method)
        assert v.item() == 0.0 and torch.all(g == 0), method
    for symbol in ("SX", "MX"):
        vc, gc = V.casadi_function(symbol)(np.zeros(dim))
        assert float(vc) == 0.0 and np.all(np.array(gc) == 0), symbol


def assert_closed_form_equals_autograd(V, x: torch.Tensor) -> None:
    va, ga = V.value_and_grad(x, create_graph=True)
    vc, gc = V.value_and_grad(x, create_graph=True, method="closed_form")
    torch.testing.assert_close(vc, va, rtol=1e-12, atol=1e-300)
    torch.testing.assert_close(gc, ga, rtol=1e-10, atol=1e-13)
    weights = torch.randn(x.shape, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    params = list(V.parameters())
    da = torch.autograd.grad((ga * weights).sum() + va.sum(), params)
    dc = torch.autograd.grad((gc * weights).sum() + vc.sum(), params)
    for a, c in zip(da, dc):
        torch.testing.assert_close(c, a, rtol=1e-9, atol=1e-11)


# =============================================================================== ICNN


def test_smoothed_relu_matches_its_piecewise_formula_and_is_c1_convex_nondecreasing():
    for d in (0.1, 1.0, 3.7):
        s = torch.cat([torch.linspace(-2 * d, 3 * d, 4001, dtype=torch.float64), torch.tensor([0.0, d])])
        piecewise = torch.where(s <= 0, 0.0, torch.where(s < d, s * s / (2 * d), s - d / 2))
        torch.testing.assert_close(smoothed_relu(s, d), piecewise, rtol=1e-15, atol=0)
        assert smoothed_relu(torch.tensor(0.0, dtype=torch.float64), d).item() == 0.0
        # derivative: autograd equals the closed form min(max(s, 0), d) / d, which is continuous
        sg = s.clone().requires_grad_(True)
        (ds,) = torch.autograd.grad(smoothed_relu(sg, d).sum(), sg)
        torch.testing.assert_close(ds, smoothed_relu_derivative(s, d), rtol=1e-14, atol=1e-15)
        assert smoothed_relu_derivative(torch.tensor(0.0, dtype=torch.float64), d).item() == 0.0
        for knot in (0.0, d):  # C1: one-sided difference quotients agree at both knots
            h = 1e-7 * d
            k = torch.tensor([knot - h, knot, knot + h], dtype=torch.float64)
            f = smoothed_relu(k, d)
            left, right = (f[1] - f[0]) / h, (f[2] - f[1]) / h
            assert abs(float(right - left)) < 1e-5
            dk = smoothed_relu_derivative(k, d)
            assert abs(float(dk[2] - dk[0])) <= 2 * h / d + 1e-15
        f = smoothed_relu(s[:4001], d)
        assert torch.all(f[1:] >= f[:-1])  # non-decreasing
        assert torch.all(f[2:] + f[:-2] - 2 * f[1:-1] >= -1e-14 * (1 + f[1:-1]))  # convex


def test_softplus_is_exact_smooth_and_overflow_free():
    z = torch.tensor([-1e6, -800.0, -30.0, -1.0, 0.0, 1.0, 30.0, 800.0, 1e6], dtype=torch.float64)
    out = softplus(z)
    ref = torch.logaddexp(torch.zeros_like(z), z)
    torch.testing.assert_close(out, ref, rtol=1e-15, atol=1e-300)
    zg = z.clone().requires_grad_(True)
    (g,) = torch.autograd.grad(softplus(zg).sum(), zg)
    torch.testing.assert_close(g, torch.sigmoid(z), rtol=1e-15, atol=1e-300)  # incl. 1/2 at 0
    # torch's built-in softplus switches to the identity above 20 (a downward jump); ours does not
    a, b = torch.tensor(20.0, dtype=torch.float64), torch.tensor(20.0 + 1e-12, dtype=torch.float64)
    assert softplus(b) >= softplus(a)


@given(raw=st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=48, max_size=48))
def test_icnn_hidden_path_weights_are_nonnegative_for_any_raw_value(raw):
    V = ICNNEnergy(2, hidden=(4, 4, 4))
    values = torch.tensor(raw, dtype=torch.float64)
    with torch.no_grad():
        start = 0
        for p in V.U_raw:
            n = p.numel()
            p.copy_(values[start : start + n].reshape(p.shape))
            start += n
    for u, r in zip(V.U, V.U_raw):
        assert torch.isfinite(u).all() and torch.all(u >= 0)
        torch.testing.assert_close(u, torch.nn.functional.softplus(r))


@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=st.floats(0.1, 5.0), shift=st.floats(-8.0, 3.0))
def test_icnn_is_convex_for_raw_weights_of_any_sign(dim, seed, scale, shift):
    V = ICNNEnergy(dim, hidden=(8, 8, 8))
    set_raw_weights(V, seed, scale, shift)
    x = random_points(dim, 300, seed, radius=3.0)
    y = random_points(dim, 300, seed + 1, radius=3.0)
    lam = torch.rand(300, 1, dtype=torch.float64, generator=torch.Generator().manual_seed(seed))
    vx, vy = V(x), V(y)
    mix = lam[:, 0] * vx + (1 - lam[:, 0]) * vy
    assert torch.all(V(lam * x + (1 - lam) * y) <= mix + 1e-12 * (1 + mix.abs()))
    assert torch.all(vx > 0) and torch.all(vx >= V.eps * (x * x).sum(-1) * (1 - 1e-12))
    # convexity + the eps term: gradV(x) . x >= V(x) - V(0) + eps |x|^2 >= 2 eps |x|^2 > 0
    g = V.grad(x)
    gx = (g * x).sum(-1)
    assert torch.all(gx >= vx + V.eps * (x * x).sum(-1) - 1e-10 * (1 + gx.abs()))
    zero = torch.zeros(1, dim, dtype=torch.float64)
    for method in ("autograd", "closed_form"):
        v0, g0 = V.value_and_grad(zero, method=method)
        assert v0.item() == 0.0 and torch.all(g0 == 0)


class _NonConvexICNN(ICNNEnergy):
    """Negative control: hidden-path weights used raw, so they can be negative."""

    @property
    def U(self):
        return list(self.U_raw)


def test_convexity_check_detects_a_network_with_negative_hidden_weights():
    V = _NonConvexICNN(2, hidden=(12, 12, 12))
    set_raw_weights(V, seed=1, scale=3.0, shift=-1.0)
    x = random_points(2, 2000, 2, radius=3.0)
    y = random_points(2, 2000, 3, radius=3.0)
    lhs, rhs = V(0.5 * (x + y)), 0.5 * (V(x) + V(y))
    assert torch.any(lhs > rhs + 1e-9 * (1 + rhs.abs())), "negative control failed: no convexity violation found"


def test_icnn_subtracts_g0_so_the_target_is_exactly_zero():
    V = ICNNEnergy(3, hidden=(8, 8))
    set_raw_weights(V, seed=5, scale=1.0)
    with torch.no_grad():
        for b in V.b:
            b.add_(4.0)  # g(0) far from 0
    zero = torch.zeros(3, dtype=torch.float64)
    assert abs(V.convex_part(zero).item()) > 1.0
    assert_exact_zero_at_target(V, 3)
    # V = sigma(g(x) - g(0)) + eps |x|^2 literally, and exact 0 also for zero rows inside a batch
    x = random_points(3, 50, 1)
    x[7] = 0.0
    expected = smoothed_relu(V.convex_part(x) - V.convex_part(zero), V.smoothing) + V.eps * (x * x).sum(-1)
    expected[7] = 0.0
    torch.testing.assert_close(V(x), expected, rtol=1e-10, atol=1e-14)
    assert V(x)[7].item() == 0.0 and torch.all(V.grad(x, method="closed_form")[7] == 0)


def test_icnn_shift_is_accurate_near_the_target():
    """The difference network gives ``g(x) - g(0)`` without cancellation: at ``|x| = 1e-11`` it
    matches the first-order value ``grad g(0) . x`` to ~1e-10, where subtracting two
    evaluations of ``g`` would be off by ~1e-16 |g| / 1e-11 ~ 1e-5 relative."""
    V = ICNNEnergy(2, hidden=(16, 16))
    set_raw_weights(V, seed=2, scale=1.0)
    with torch.no_grad():
        for b in V.b:
            b.add_(3.0)
    d = unit_directions(2, 40, seed=4)
    x = 1e-11 * d
    s, _ = V._shifted(x, need_grad=False)
    _, grad0 = V._shifted(torch.zeros(1, 2, dtype=torch.float64), need_grad=True)
    first_order = x @ grad0[0]
    keep = first_order.abs() > 1e-3 * 1e-11 * grad0.norm()  # skip directions nearly tangent
    torch.testing.assert_close(s[keep], first_order[keep], rtol=1e-8, atol=0)


@pytest.mark.parametrize("dim", DIMS)
def test_icnn_closed_form_gradient_and_casadi_twin(dim):
    V = ICNNEnergy(dim, hidden=(10, 10, 10))
    set_raw_weights(V, seed=dim, scale=1.5)
    x = torch.cat([random_points(dim, 60, 4, radius=3.0), 1e-9 * unit_directions(dim, 4, 1)])
    assert_closed_form_equals_autograd(V, x)
    v, g = V.value_and_grad(x)
    for symbol in ("SX", "MX"):
        vc, gc = V.casadi_function(symbol)(x.numpy().T)
        np.testing.assert_allclose(np.array(vc).ravel(), v.numpy(), rtol=1e-11, atol=1e-14)
        np.testing.assert_allclose(np.array(gc).T, g.numpy(), rtol=1e-10, atol=1e-13)


def test_icnn_options_are_validated_and_recorded():
    V = make("icnn", 2, hidden=[5, 6], eps=1e-2, smoothing=0.5)
    assert V.config == {"hidden": [5, 6], "eps": 1e-2, "smoothing": 0.5}
    assert type(V).properties.convex and type(V).properties.smoothness == "C1"
    for bad in ({"hidden": ()}, {"hidden": (4, 0)}, {"hidden": (2.5,)}, {"eps": 0.0}, {"smoothing": -1.0}):
        ((key, value),) = bad.items()
        with pytest.raises(InvalidInputError, match=rf"option '{key}' of 'icnn' expects .*, got {re.escape(repr(value))}$"):
            make("icnn", 2, **bad)


# =============================================================================== NEUM


raw_values = st.one_of(st.floats(-1e3, 1e3, allow_nan=False), st.sampled_from([0.0, -800.0, -50.0, 50.0]))


@pytest.mark.parametrize("dim", DIMS)
@given(data=st.data())
def test_neum_constraints_hold_for_arbitrary_raw_parameters(dim, data):
    m = 6
    V = NEUMEnergy(dim, units=m)
    with torch.no_grad():
        for p in (V.w_raw, V.c_raw, V.A1, V.b):
            vals = data.draw(st.lists(raw_values, min_size=p.numel(), max_size=p.numel()))
            p.copy_(torch.tensor(vals, dtype=torch.float64).reshape(p.shape))
    w, A0, A1 = V.w, V.A0, V.A1
    norm1 = A1.norm(dim=-1)
    assert torch.all(w > 0) and torch.all(A0 > 0)
    assert torch.all(A0 * A0 > (A1 * A1).sum(-1)), "A0^2 > |A1|^2 violated"
    assert torch.all(A0 > norm1)
    # the worst direction d = -A1_i / |A1_i| still gives a positive radial coefficient k_i
    worst = torch.where(norm1[:, None] > 0, -A1 / norm1.clamp_min(1e-300)[:, None], torch.zeros_like(A1))
    assert torch.all(A0 + (A1 * worst).sum(-1) > 0)
    d = unit_directions(dim, 50, seed=0)
    assert torch.all(A0[None] + d @ A1.T > 0)
    torch.testing.assert_close(V.A[:, 0], A0)


@pytest.mark.parametrize("dim", DIMS)
@given(seed=seeds, scale=st.floats(0.1, 3.0), shift=st.floats(-6.0, 2.0))
def test_neum_increases_along_rays_for_random_raw_weights(dim, seed, scale, shift):
    V = NEUMEnergy(dim, units=10)
    set_raw_weights(V, seed, scale, shift)
    assert ray_violations(V, dim, seed) == 0
    x = random_points(dim, 200, seed, radius=3.0)
    vx, g = V.value_and_grad(x, method="closed_form")
    r2 = (x * x).sum(-1)
    assert torch.all(vx >= V.alpha * r2 * (1 - 1e-12))  # V >= alpha |x|^2: radially unbounded
    assert torch.all((g * x).sum(-1) >= 2 * V.alpha * r2 * (1 - 1e-9))  # |gradV| >= 2 alpha |x|
    zero = torch.zeros(1, dim, dtype=torch.float64)
    v0, g0 = V.value_and_grad(zero, method="closed_form")
    assert v0.item() == 0.0 and torch.all(g0 == 0)


class _UnconstrainedNEUM(NEUMEnergy):
    """Negative control: ``A_0 = c_raw`` used raw, so it can be negative."""

    @property
    def A0(self):
        return self.c_raw


def test_ray_check_detects_a_neum_with_negative_first_column():
    V = _UnconstrainedNEUM(2, units=10)
    with torch.no_grad():
        V.c_raw.fill_(-1.0)
        V.w_raw.fill_(0.5)
    assert ray_violations(V, 2, seed=0) > 0, "negative control failed: V increases along every ray"
    assert ray_violations(NEUMEnergy(2, units=10), 2, seed=0) == 0


@pytest.mark.parametrize("dim", DIMS)
def test_neum_is_exact_and_finite_at_and_near_the_target(dim):
    V = NEUMEnergy(dim)
    set_raw_weights(V, seed=3, scale=2.0)
    assert_exact_zero_at_target(V, dim)
    d = unit_directions(dim, 10, seed=1)
    F = {s: V.casadi_function(s) for s in ("SX", "MX")}
    for radius in (1e-300, 1e-150, 1e-100, 1e-99, 1e-30, 1e-12, 1e-6, 1.0, 1e6):
        x = d * radius
        for method in ("autograd", "closed_form"):
            v, g = V.value_and_grad(x, method=method)
            assert torch.isfinite(v).all() and torch.isfinite(g).all(), (radius, method)
            if radius >= 1e-150:
                assert torch.all(v > 0), (radius, method)
        for fn in F.values():
            vc, gc = fn(x.numpy().T)
            assert np.isfinite(np.array(vc)).all() and np.isfinite(np.array(gc)).all(), radius
    # gradV -> 0 like r^e at the target (C1)
    small = V.grad(1e-12 * d, method="closed_form").norm(dim=-1)
    assert torch.all(small < 1e-12 ** V.e * 1e2)


def test_neum_equals_the_paper_formula():
    V = NEUMEnergy(3, units=7, e=0.3, alpha=2e-3, scale=1.7)
    set_raw_weights(V, seed=8, scale=1.2)
    x = random_points(3, 200, 9, radius=3.0)
    r = x.norm(dim=-1, keepdim=True)
    z = torch.cat([r ** (1 + V.e), r**V.e * x], dim=-1) / V.scale
    A, w, b = V.A, V.w, V.b
    paper = torch.tanh(z @ A.T + b) @ w - torch.tanh(b) @ w + V.alpha * (x * x).sum(-1)
    torch.testing.assert_close(V(x), paper, rtol=1e-11, atol=1e-14)
    torch.testing.assert_close(V.features(x), z, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("dim", DIMS)
def test_neum_closed_form_gradient_and_casadi_twin(dim):
    V = NEUMEnergy(dim, units=8, e=0.2)
    set_raw_weights(V, seed=dim + 10, scale=1.5)
    x = torch.cat([random_points(dim, 60, 4, radius=3.0), 1e-9 * unit_directions(dim, 4, 1)])
    assert_closed_form_equals_autograd(V, x)
    v, g = V.value_and_grad(x)
    for symbol in ("SX", "MX"):
        vc, gc = V.casadi_function(symbol)(x.numpy().T)
        np.testing.assert_allclose(np.array(vc).ravel(), v.numpy(), rtol=1e-11, atol=1e-14)
        np.testing.assert_allclose(np.array(gc).T, g.numpy(), rtol=1e-10, atol=1e-13)


def test_neum_options_are_validated_and_recorded(tmp_path):
    V = make("neum", 3, units=4, e=0.5, alpha=1e-2, scale=2.0)
    assert V.config == {"units": 4, "e": 0.5, "alpha": 1e-2, "scale": 2.0}
    assert not type(V).properties.convex and type(V).properties.radially_increasing
    set_raw_weights(V, seed=0, scale=1.0)
    W = load_energy(V.save(tmp_path / "neum.pt"))
    x = random_points(3, 20, 0)
    assert type(W) is NEUMEnergy and torch.equal(W(x), V(x))
    for bad in ({"units": 0}, {"e": 0.0}, {"e": 1.5}, {"alpha": 0.0}, {"scale": -1.0}):
        ((key, value),) = bad.items()
        with pytest.raises(InvalidInputError, match=rf"option '{key}' of 'neum' expects .*, got {re.escape(repr(value))}$"):
            make("neum", 2, **bad)
    sym = ca.SX.sym("x", 3, 1)
    assert isinstance(V.to_casadi(sym), ca.SX)
