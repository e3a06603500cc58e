"""WSAQF and SOS energies beyond the shared suite: exact formulas, smoothness, monomials, and
the critical-point claims (WSAQF has none for any weights; SOS can, and one is planted)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize
import torch
from hypothesis import given
from hypothesis import strategies as st

from lyapcert.energies import family, load_energy, make
from lyapcert.energies.sos import SOSEnergy, monomial_exponents
from lyapcert.energies.wsaqf import WSAQFEnergy
from lyapcert.errors import InvalidInputError

from tests.helpers import random_energy, random_points, unit_directions

seeds = st.integers(0, 2**20)
f64 = torch.float64


def t64(a):
    return torch.as_tensor(np.asarray(a, dtype=float), dtype=f64)


def factor(P, eps):
    """Lower-triangular ``L`` with ``L L^T + eps I = P``."""
    P = np.asarray(P, dtype=float)
    return t64(np.linalg.cholesky(P - eps * np.eye(len(P))))


def set_wsaqf(V, P0, Ps, mus):
    with torch.no_grad():
        V.L0.copy_(factor(P0, V.eps))
        for l, P in enumerate(Ps):
            V.L[l].copy_(factor(P, V.eps))
        V.mu.copy_(t64(mus))


def set_sos(V, Q):
    with torch.no_grad():
        V.L.copy_(factor(Q, V.eps))


def all_grads(V, x):
    """gradV by autograd, by the closed form and by CasADi (SX), as NumPy arrays."""
    x = t64(x)
    ga = V.grad(x).numpy()
    gc = V.grad(x, method="closed_form").numpy()
    _, gx = V.casadi_function("SX")(x.numpy().T)
    return ga, gc, np.array(gx).T


def hessian(V, x):
    x = t64(x)[None].requires_grad_(True)
    g = V.grad(x, create_graph=True)[0]
    return torch.stack([torch.autograd.grad(g[i], x, retain_graph=True)[0][0] for i in range(V.dim)]).detach()


# ============================================================================ WSAQF

# 2-D hand case: P0 = diag(1, 2), P1 = [[1, .5], [.5, 1]], mu1 = (1, 0).
HAND_P0 = [[1.0, 0.0], [0.0, 2.0]]
HAND_P1 = [[1.0, 0.5], [0.5, 1.0]]
HAND_MU = [[1.0, 0.0]]
#           x             V       gradV            (a1 = x^T P1 (x - mu1))
HAND_CASES = [
    ((2.0, 0.0), 8.0, (16.0, 6.0)),  # a1 = 2: 4 + 2^2
    ((0.5, 0.0), 0.25, (1.0, 0.0)),  # a1 = -0.25: term off
    ((0.0, 1.0), 2.25, (0.0, 5.5)),  # a1 = 0.5: 2 + 0.5^2
    ((-1.0, -1.0), 23.25, (-38.0, -35.5)),  # a1 = 4.5: 3 + 4.5^2
]


def hand_wsaqf():
    V = make("wsaqf", 2, terms=1)
    set_wsaqf(V, HAND_P0, [HAND_P1], HAND_MU)
    return V


def test_wsaqf_hand_computed_values_and_gradients():
    V = hand_wsaqf()
    xs = [c[0] for c in HAND_CASES]
    v = V(t64(xs)).detach().numpy()
    vc, _ = V.casadi_function("MX")(np.array(xs).T)
    np.testing.assert_allclose(v, [c[1] for c in HAND_CASES], rtol=1e-12)
    np.testing.assert_allclose(np.array(vc).ravel(), [c[1] for c in HAND_CASES], rtol=1e-12)
    for g in all_grads(V, xs):
        np.testing.assert_allclose(g, [c[2] for c in HAND_CASES], rtol=1e-12, atol=1e-12)


@given(seed=seeds, dim=st.sampled_from([2, 3, 4]), terms=st.integers(1, 4))
def test_wsaqf_matches_the_formula_written_in_numpy(seed, dim, terms):
    V = random_energy("wsaqf", dim, seed, 1.3, terms=terms)
    P0, P, mu = V.P0.detach().numpy(), V.P.detach().numpy(), V.mu.detach().numpy()
    x = random_points(dim, 30, seed).numpy()
    a = np.einsum("ni,lij,nlj->nl", x, P, x[:, None, :] - mu[None])
    v = np.einsum("ni,ij,nj->n", x, P0, x) + (np.maximum(0, a) ** 2).sum(1)
    grad_a = 2 * np.einsum("lij,nj->nli", P, x) - np.einsum("lij,lj->li", P, mu)[None]  # 2 P_l x - P_l mu_l
    g = 2 * x @ P0 + 2 * np.einsum("nl,nli->ni", np.maximum(0, a), grad_a)
    np.testing.assert_allclose(V(t64(x)).detach().numpy(), v, rtol=1e-12)
    for gv in all_grads(V, x):
        np.testing.assert_allclose(gv, g, rtol=1e-10, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(P) >= V.eps * (1 - 1e-9)) and np.linalg.eigvalsh(P0).min() >= V.eps * (1 - 1e-9)


def test_wsaqf_is_c1_not_c2_across_the_switching_surface_hand_case():
    V = hand_wsaqf()
    # (1, 0) lies on a1 = 0 (x - mu1 = 0); the outward normal is grad a1 = 2 P1 x - P1 mu1.
    xs = np.array([1.0, 0.0])
    n = 2 * np.array(HAND_P1) @ xs - np.array(HAND_P1) @ HAND_MU[0]
    jumps = []
    for h in (1e-3, 1e-5, 1e-7):
        gp, gm = V.grad(t64([xs + h * n, xs - h * n])).numpy()
        jumps.append(np.linalg.norm(gp - gm))
    # C1: the gradient jump is O(h) and vanishes with h.
    assert jumps[0] < 1e-2 and jumps[1] < 1e-4 and jumps[2] < 1e-6
    # not C2: the Hessian jumps by 2 n n^T however small h is.
    h = 1e-8
    jump = (hessian(V, xs + h * n) - hessian(V, xs - h * n)).numpy()
    np.testing.assert_allclose(jump, 2 * np.outer(n, n), atol=1e-6)
    assert np.linalg.norm(jump) > 1.0
    assert family("wsaqf").properties.smoothness == "C1"


@given(seed=seeds, dim=st.sampled_from([2, 3]))
def test_wsaqf_gradient_continuous_and_hessian_jumping_on_random_switching_surfaces(seed, dim):
    V = random_energy("wsaqf", dim, seed, 1.5, terms=1)
    P, mu = V.P[0].detach().numpy(), V.mu[0].detach().numpy()
    # Along d = mu / |mu|, a(t d) = t^2 d^T P d - t d^T P mu vanishes at t* = d^T P mu / d^T P d > 0.
    d = mu / np.linalg.norm(mu)
    xs = (d @ P @ mu) / (d @ P @ d) * d
    n = 2 * P @ xs - P @ mu
    n /= np.linalg.norm(n)
    gn = np.linalg.norm(2 * P @ xs - P @ mu)
    h = 1e-7
    gp, gm = V.grad(t64([xs + h * n, xs - h * n])).numpy()
    assert np.linalg.norm(gp - gm) <= 1e-5 * (1 + np.linalg.norm(gp))
    jump = (hessian(V, xs + h * n) - hessian(V, xs - h * n)).numpy()
    np.testing.assert_allclose(jump, 2 * gn**2 * np.outer(n, n), atol=1e-4 * (1 + gn**2))


def adversarial_wsaqf(dim, seed):
    """The brief's suspected bad case: tiny P0 and eps, one big term, mu far from the target."""
    rng = np.random.default_rng(seed)
    V = make("wsaqf", dim, terms=2, eps=1e-6)
    with torch.no_grad():
        V.L0.copy_(1e-3 * torch.eye(dim, dtype=f64))
        V.L.copy_(t64(rng.normal(size=(2, dim, dim)) * [[[10.0]], [[0.3]]]))
        V.mu.copy_(t64(rng.normal(size=(2, dim)) * rng.uniform(1, 100, size=(2, 1))))
    return V


@given(seed=seeds, dim=st.sampled_from([2, 3]))
def test_wsaqf_x_dot_grad_identity_gives_radial_increase_for_any_weights(seed, dim):
    """x . gradV = 2 x^T P0 x + sum 2 max(0, a_l) (a_l + x^T P_l x) >= 2 x^T P0 x > 0."""
    V = adversarial_wsaqf(dim, seed)
    mu = V.mu.detach()
    near = [m + random_points(dim, 100, seed + 1 + l, radius=5.0) for l, m in enumerate(mu)]
    x = torch.cat([random_points(dim, 200, seed, radius=200.0), *near])
    P0, P = V.P0.detach(), V.P.detach()
    a = torch.einsum("ni,lij,nlj->nl", x, P, x[:, None] - mu[None])
    q0, q = torch.einsum("ni,ij,nj->n", x, P0, x), torch.einsum("ni,lij,nj->nl", x, P, x)
    xg = (x * V.grad(x)).sum(-1)
    expected = 2 * q0 + 2 * (torch.relu(a) * (a + q)).sum(-1)
    assert torch.allclose(xg, expected, rtol=1e-9, atol=1e-12)
    assert torch.all(xg >= 2 * q0 * (1 - 1e-9)) and torch.all(q0 > 0)


@pytest.mark.parametrize("dim", [2, 3])
def test_wsaqf_has_no_spurious_critical_point_even_in_the_adversarial_case(dim):
    """No counterexample exists: |gradV(x)| >= x . gradV / |x| >= 2 lambda_min(P0) |x|.

    Checked densely where the brief expected a critical point: a box holding the target and
    both (far) centres mu_l, and both sides of every switching surface a_l = 0, where a term
    has just switched on and is smallest relative to its gradient.
    """
    V = adversarial_wsaqf(dim, seed=3)
    lam0 = float(torch.linalg.eigvalsh(V.P0.detach()).min())
    P, mu = V.P.detach(), V.mu.detach()
    rng = np.random.default_rng(0)
    lo, hi = np.minimum(mu.min(0).values.numpy(), 0) - 5, np.maximum(mu.max(0).values.numpy(), 0) + 5
    box = t64(rng.uniform(lo, hi, size=(100_000, dim)))
    d = unit_directions(dim, 20_000, seed=1)
    surface = []
    for l in range(2):  # a_l(t d) = t^2 d^T P d - t d^T P mu = 0 at t* = d^T P mu / d^T P d
        c, q = d @ (P[l] @ mu[l]), torch.einsum("ni,ij,nj->n", d, P[l], d)
        t = (c / q)[c > 0]
        for f in (1 - 1e-9, 1 + 1e-9, 1 + 1e-6, 1 + 1e-3):
            surface.append(f * t[:, None] * d[c > 0])
    x = torch.cat([box, *surface])
    g = V.grad(x, method="closed_form")
    ratio = g.norm(dim=-1) / (2 * lam0 * x.norm(dim=-1))
    assert ratio.min() >= 1 - 1e-9
    assert (x * g).sum(-1).min() > 0
    # and V increases along the ray through each mu_l (the term switches on at t* < 1, never dips).
    t = torch.linspace(1e-3, 2.0, 2000, dtype=f64)
    for l in range(2):
        vals = V(t[:, None] * mu[l][None]).detach()
        assert torch.all(vals[1:] > vals[:-1])


@given(seed=seeds, dim=st.sampled_from([2, 3]))
def test_wsaqf_is_convex_even_for_adversarial_weights(seed, dim):
    V = adversarial_wsaqf(dim, seed)
    mu = V.mu.detach()
    a = mu[0] + random_points(dim, 300, seed, radius=20.0)
    b = mu[1] + random_points(dim, 300, seed + 1, radius=20.0)
    lam = torch.rand(300, 1, dtype=f64, generator=torch.Generator().manual_seed(seed))
    lhs = V(lam * a + (1 - lam) * b)
    rhs = lam[:, 0] * V(a) + (1 - lam[:, 0]) * V(b)
    assert torch.all(lhs <= rhs + 1e-12 * (1 + rhs.abs()))


def test_wsaqf_options_init_and_errors(tmp_path):
    V = make("wsaqf", 3)
    assert isinstance(V, WSAQFEnergy) and V.config == {"terms": 2, "eps": 1e-3}
    assert V.P.shape == (2, 3, 3) and V.mu.shape == (2, 3)
    W = make("wsaqf", 2, terms=4, eps=0.01)
    assert W.P.shape == (4, 2, 2) and W.config == {"terms": 4, "eps": 0.01}
    assert type(load_energy(W.save(tmp_path / "w.pt"))) is WSAQFEnergy
    torch.manual_seed(0)
    x = random_points(3, 500, seed=0, radius=1.0)
    ratio = make("wsaqf", 3)(x).detach() / (x * x).sum(-1)
    assert torch.all(ratio >= 1.0) and torch.all(ratio <= 2.0), "a fresh WSAQF should be ~|x|^2 on the unit ball"
    for bad in (0, -1, 1.5, True):
        with pytest.raises(InvalidInputError, match="option 'terms' of 'wsaqf' expects an integer >= 1, got"):
            make("wsaqf", 2, terms=bad)
    with pytest.raises(InvalidInputError, match="option 'eps' of 'wsaqf' expects a finite number > 0, got 0$"):
        make("wsaqf", 2, eps=0)
    V32 = make("wsaqf", 2, dtype=torch.float32)
    assert V32.grad(torch.ones(4, 2), method="closed_form").dtype == torch.float32


# ============================================================================ SOS


def test_monomial_lists_for_small_cases():
    assert monomial_exponents(2, 2).tolist() == [[1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    assert monomial_exponents(3, 2).tolist() == [
        [1, 0, 0], [0, 1, 0], [0, 0, 1],
        [2, 0, 0], [1, 1, 0], [1, 0, 1], [0, 2, 0], [0, 1, 1], [0, 0, 2],
    ]  # fmt: skip
    assert monomial_exponents(2, 3)[5:].tolist() == [[3, 0], [2, 1], [1, 2], [0, 3]]
    with pytest.raises(InvalidInputError, match="degree must be an integer >= 1, got 0"):
        monomial_exponents(2, 0)


@given(dim=st.integers(1, 6), degree=st.integers(1, 4))
def test_monomial_exponents_count_order_and_uniqueness(dim, degree):
    e = monomial_exponents(dim, degree)
    assert e.shape == (math.comb(dim + degree, degree) - 1, dim)
    assert len({tuple(r) for r in e}) == len(e) and e.min() >= 0
    deg = e.sum(1)
    assert np.all(np.diff(deg) >= 0) and deg.min() == 1 and deg.max() == degree
    for k in range(1, degree + 1):  # graded lex, largest first, within each degree
        block = [tuple(r) for r in e[deg == k]]
        assert block == sorted(block, reverse=True)


@given(seed=seeds, dim=st.sampled_from([2, 3, 4]), degree=st.integers(1, 3))
def test_sos_monomials_and_value_match_numpy(seed, dim, degree):
    V = random_energy("sos", dim, seed, 1.2, degree=degree)
    x = random_points(dim, 40, seed)
    e = monomial_exponents(dim, degree)
    m = np.prod(x.numpy()[:, None, :] ** e[None], axis=-1)
    np.testing.assert_allclose(V.monomials(x).numpy(), m, rtol=1e-13)
    np.testing.assert_array_equal(V.exponents, e)
    Q = V.Q.detach().numpy()
    np.testing.assert_allclose(V(x).detach().numpy(), np.einsum("ni,ij,nj->n", m, Q, m), rtol=1e-11)
    ga, gc, gx = all_grads(V, x)
    np.testing.assert_allclose(gc, ga, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(gx, ga, rtol=1e-9, atol=1e-12)


def test_sos_hand_computed_case():
    """Q = diag(1..5) + 0.5 (e1 e3^T + e3 e1^T): V = x1^2 + 2 x2^2 + 3 x1^4 + 4 x1^2 x2^2 + 5 x2^4 + x1^3."""
    V = make("sos", 2)
    Q = np.diag([1.0, 2, 3, 4, 5])
    Q[0, 2] = Q[2, 0] = 0.5
    set_sos(V, Q)
    np.testing.assert_allclose(V.Q.detach().numpy(), Q, atol=1e-14)
    v = V(t64([[1.0, 2.0], [-1.0, 0.0]])).detach().numpy()
    np.testing.assert_allclose(v, [109.0, 3.0], rtol=1e-13)  # 1+8+3+16+80+1;  1+3-1
    for g in all_grads(V, [[1.0, 2.0]]):
        np.testing.assert_allclose(g, [[49.0, 184.0]], rtol=1e-13)


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_sos_derivatives_finite_at_the_target(degree):
    V = random_energy("sos", 3, seed=1, weight_scale=1.5, degree=degree)
    zero = torch.zeros(1, 3, dtype=f64)
    for method in ("autograd", "closed_form"):
        v, g = V.value_and_grad(zero, method=method)
        assert v.item() == 0.0 and torch.all(g == 0)
    H = hessian(V, np.zeros(3))
    assert torch.isfinite(H).all()
    torch.testing.assert_close(H, 2 * V.Q.detach()[:3, :3], rtol=1e-12, atol=1e-14)
    # training differentiates gradV with respect to the weights, also at the target
    gc = V.grad(zero.requires_grad_(True), create_graph=True, method="closed_form")
    (dL,) = torch.autograd.grad(gc.sum() + V(zero).sum(), V.L, allow_unused=True)
    assert dL is None or torch.isfinite(dL).all()


# Along x1 the planted V is a t^2 - b t^3 + c t^4: a sum of squares for b^2 < 4ac, with a
# second local minimum for b^2 > 32 ac / 9. a = c = 1, b = 1.95 (b^2 = 3.8025).
SPURIOUS_B = 1.95


def planted_sos(dim=2):
    V = make("sos", dim)
    Q = np.eye(V.size)
    Q[0, dim] = Q[dim, 0] = -SPURIOUS_B / 2  # couples x1 and x1^2 (monomial index dim)
    set_sos(V, Q)
    return V


@pytest.mark.parametrize("dim", [2, 3])
def test_sos_planted_spurious_local_minimum_and_saddle(dim):
    V = planted_sos(dim)
    assert torch.linalg.eigvalsh(V.Q.detach()).min() > V.eps  # a genuine member of the family
    # dV/dx1 on the x1 axis = t (4 t^2 - 3 b t + 2): roots t = (3b -+ sqrt(9 b^2 - 32)) / 8.
    disc = math.sqrt(9 * SPURIOUS_B**2 - 32)
    t_saddle, t_min = (3 * SPURIOUS_B - disc) / 8, (3 * SPURIOUS_B + disc) / 8
    e1 = np.eye(dim)[0]

    def fun(x):
        v, g = V.value_and_grad(t64(x)[None])
        return float(v[0]), g[0].numpy()

    found = scipy.optimize.minimize(fun, e1 + 0.1, jac=True, method="BFGS", options={"gtol": 1e-12})
    np.testing.assert_allclose(found.x, t_min * e1, atol=1e-7)
    for t, kind in ((t_min, "min"), (t_saddle, "saddle")):
        ga, gc, gx = all_grads(V, [t * e1])
        for g in (ga, gc, gx):
            assert np.linalg.norm(g) < 1e-12, f"gradV != 0 at the planted {kind}"
        eig = np.linalg.eigvalsh(hessian(V, t * e1).numpy())
        assert (eig.min() > 0.1) if kind == "min" else (eig.min() < -0.1 < 0.1 < eig.max())
    v_min, v_saddle = (V(t64([t * e1])).item() for t in (t_min, t_saddle))
    assert 0 < v_min < v_saddle  # positive definite, yet V falls outward along the ray from the saddle
    props = family("sos").properties
    assert not (props.unique_minimum or props.radially_increasing or props.convex)
    assert props.positive_definite and props.radially_unbounded


def test_sos_options_init_and_errors():
    V = make("sos", 3)
    assert isinstance(V, SOSEnergy) and V.config == {"degree": 2, "eps": 1e-3}
    assert V.Q.shape == (9, 9) and make("sos", 2, degree=3).Q.shape == (9, 9)
    x = random_points(3, 500, seed=0, radius=1.0)
    ratio = V(x).detach() / (x * x).sum(-1)
    assert torch.all(ratio >= 1.0) and torch.all(ratio <= 1.1), "a fresh SOS should be ~|x|^2 on the unit ball"
    d = unit_directions(3, 20, seed=0)
    assert torch.all(V(1e3 * d) >= V.eps * 1e6)  # V >= eps |x|^2
    for bad in (0, 2.0, False):
        with pytest.raises(InvalidInputError, match="option 'degree' of 'sos' expects an integer >= 1, got"):
            make("sos", 2, degree=bad)
    with pytest.raises(InvalidInputError, match="option 'eps' of 'sos' expects a finite number > 0, got -1$"):
        make("sos", 2, eps=-1)
    V32 = make("sos", 2, degree=3, dtype=torch.float32)
    assert V32.grad(torch.ones(4, 2), method="closed_form").dtype == torch.float32
