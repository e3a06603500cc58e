"""The direction of ``gradJ`` the shaping stage turns ``gradV`` towards (lyapcert.given.targets
``cost_to_go_gradient``, lyapcert.given.samples ``target_directions``, lyapcert.given.training
``gradients`` / ``direction_loss``).

* property: the central differences of a smooth ``J`` are its gradient; across a planted jump
  the row is refused, not given a slope;
* the simulated directions on Van der Pol satisfy the decay law ``gradJ . f = -|x|^2``
  (the physics of the cost-to-go, not the finite differences' arithmetic);
* property: ``gradients`` is autograd's for the plain network and a family; the loss is 0 for
  ``D = gradW / |gradW|`` and grows with the angle;
* ``direction_weight = 0`` runs no extra simulation.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import lyapcert.given.fit as fit_module
from lyapcert.energies import registry
from lyapcert.given.fit import DEFAULTS
from lyapcert.given.problem import given_problem
from lyapcert.given.samples import half_side, simulate, target_directions
from lyapcert.given.targets import cost_to_go_gradient
from lyapcert.given.training import PlainNetwork, TrainingData, direction_loss, gradients


@settings(deadline=None, max_examples=25)
@given(st.integers(0, 10_000), st.integers(1, 4))
def test_central_differences_are_the_gradient(seed, n):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    Q, b = M @ M.T + np.eye(n), rng.normal(size=n)

    def J_of(Z):
        return np.einsum("ij,jk,ik->i", Z, Q, Z) + np.sin(Z @ b) + 2.0

    X = rng.uniform(-2, 2, (50, n))
    G, ok = cost_to_go_gradient(J_of, X, J_of(X), 1e-5)
    expected = 2 * X @ Q + np.cos(X @ b)[:, None] * b
    assert ok.all()
    assert np.allclose(G, expected, rtol=1e-6, atol=1e-6 * (1 + np.abs(expected).max()))


@settings(deadline=None, max_examples=25)
@given(st.integers(0, 10_000), st.floats(0.05, 5.0))
def test_a_jump_is_refused_not_differenced(seed, jump):
    """``J = |x|^2 + jump [x_0 > 0]``: a row within ``h`` of the plane straddles the jump."""
    rng = np.random.default_rng(seed)
    h = 1e-4

    def J_of(Z):
        return (Z**2).sum(1) + jump * (Z[:, 0] > 0)

    X = rng.uniform(-1, 1, (200, 2))
    X[:100, 0] = rng.uniform(-0.9 * h, 0.9 * h, 100)  # straddling
    X[100:, 0] = np.where(np.abs(X[100:, 0]) < 2 * h, 0.5, X[100:, 0])  # clear of it
    G, ok = cost_to_go_gradient(J_of, X, J_of(X), h)
    assert not ok[:100].any() and np.all(G[:100] == 0)
    assert ok[100:].all() and np.allclose(G[100:], 2 * X[100:], atol=1e-6)


def test_infinite_neighbours_are_refused():
    def J_of(Z):
        return np.where(Z[:, 0] > 1.0, np.inf, (Z**2).sum(1))

    X = np.array([[1.0 - 1e-6, 0.0], [0.5, 0.5]])
    _, ok = cost_to_go_gradient(J_of, X, J_of(X), 1e-5)
    assert ok.tolist() == [False, True]


def test_simulated_directions_obey_the_decay_law():
    """Along the flow ``d/dt J = -|x|^2``, so ``gradJ . f = -|x|^2``; checked on the simulated
    ``J`` of Van der Pol mu = 1 at 200 points of the band (relative error below 1e-3 at 95%)."""
    prob = given_problem("van_der_pol_mu_1")
    opt = dict(DEFAULTS)
    X = np.random.default_rng(3).uniform(prob.lo, prob.hi, (3000, 2))
    J = simulate(prob, X, opt)
    D, graded = target_directions(prob, opt, X, J)
    band = graded & (J < opt["j_clip"])
    assert band.sum() >= 200
    Xb, Jb = X[band][:200], J[band][:200]
    G, ok = cost_to_go_gradient(lambda Z: simulate(prob, Z, opt), Xb, Jb, 1e-5 * half_side(prob))
    q = (Xb**2).sum(1)
    rel = np.abs((G * prob.field_np(Xb)).sum(1) + q) / q
    assert ok.mean() > 0.95 and np.quantile(rel[ok], 0.95) < 1e-3
    assert np.allclose(np.linalg.norm(D[graded], axis=1), 1.0)
    Db = D[band][:200][ok]  # the directions the loss is given are those of this gradJ
    assert np.allclose(Db, G[ok] / np.linalg.norm(G[ok], axis=1, keepdims=True), atol=1e-9)
    assert np.all(J[graded] >= 0.25 * opt["j_inner"]) and np.all(J[graded] < opt["j_clip"])


def _models(dim):
    torch.manual_seed(0)
    return [PlainNetwork(dim, [7, 5], dtype=torch.float64), registry.make("qf", dim, dtype=torch.float64)]


@settings(deadline=None, max_examples=10)
@given(st.integers(2, 4), st.integers(0, 1000))
def test_gradients_are_autograds(dim, seed):
    torch.manual_seed(seed)
    X = torch.randn(33, dim, dtype=torch.float64)
    for model in _models(dim):
        x = X.clone().requires_grad_(True)
        (expected,) = torch.autograd.grad(model(x).sum(), x)
        assert torch.allclose(gradients(model, X), expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 0.01, 0.3, 1.0])
def test_the_loss_is_the_distance_of_the_directions(angle):
    """``D`` rotated by ``angle`` from ``gradW``: the loss is the chord ``2 sin(angle / 2)``."""
    model = _models(2)[0]
    X = torch.randn(64, 2, dtype=torch.float64)
    g = gradients(model, X).detach()
    u = g / g.norm(dim=1, keepdim=True)
    c, s = np.cos(angle), np.sin(angle)
    D = torch.stack([c * u[:, 0] - s * u[:, 1], s * u[:, 0] + c * u[:, 1]], dim=1)
    n = len(X)
    zeros = np.zeros(n)
    d = TrainingData.of(X.numpy(), X.numpy(), zeros, 1.0, 0.5, directions=(D.numpy(), np.ones(n, dtype=bool)))
    d.X = X  # float64 model, float64 samples
    d.D = D
    loss = float(direction_loss(model, d, torch.arange(n)).detach())
    assert abs(loss - 2 * np.sin(angle / 2)) < 1e-6
    d.graded[:] = False
    assert float(direction_loss(model, d, torch.arange(n)).detach()) == 0.0


def test_no_direction_weight_no_simulation(monkeypatch):
    def refuse(*_a, **_k):
        raise AssertionError("target_directions called with direction_weight = 0")

    monkeypatch.setattr(fit_module, "target_directions", refuse)
    r = fit_module.fit_certificate(
        "van_der_pol_mu_1", direction_weight=0.0, samples=500, boundary_samples=100, face_samples=50,
        near_samples=50, steps=5, shape_steps=5, batch=64, proof={"time_limit": 2.0},
    )  # fmt: skip
    assert r.options["direction_weight"] == 0.0 and r.samples["directions"] == 0


def test_a_direction_weight_grades_the_band_samples():
    r = fit_module.fit_certificate(
        "van_der_pol_mu_1", direction_weight=1.0, samples=500, boundary_samples=300, face_samples=50,
        near_samples=50, steps=5, shape_steps=5, batch=64, proof={"time_limit": 2.0},
    )  # fmt: skip
    assert 50 <= r.samples["directions"] <= r.samples["inside"]
