"""Convex (SDP) fitting of a Gram-form energy (lyapcert.fit.convex)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import torch

from lyapcert.fit.convex import fit_convex
from lyapcert.data import from_arrays, load_lasa
from lyapcert.energies import make
from lyapcert.errors import InvalidInputError, MissingCapabilityError


def linear_demos(A: np.ndarray, starts: np.ndarray, T: float = 6.0, steps: int = 150):
    t = np.linspace(0, T, steps)
    paths = [np.stack([scipy.linalg.expm(A * ti) @ s for ti in t]) for s in starts]
    vels = [p @ A.T for p in paths]
    return from_arrays(paths, vels, times=t, target=np.zeros(A.shape[0]), target_tol=None)


def test_convex_qf_recovers_a_lyapunov_certificate_of_a_linear_system():
    A = np.array([[-1.0, 3.0], [-0.3, -1.0]])
    starts = np.array([[1.0, 0.0], [0.0, 1.0], [-0.7, 0.7], [0.5, -0.9]])
    demos = linear_demos(A, starts)
    X, Xdot = demos.stacked()
    V = make("qf", 2)
    res = fit_convex(V, X, Xdot, gamma=1e-3)
    assert res.status == "optimal" and res.total_slack < 1e-6
    assert res.min_eigenvalue > V.eps
    g = V.grad(torch.as_tensor(X))
    assert torch.all((g * torch.as_tensor(Xdot)).sum(-1) < 0)  # decrease on every sample
    # The identity fails on this rotation-dominated system (it is what the SDP had to fix).
    assert np.any(np.sum(X * Xdot, axis=1) > 0)


def test_convex_fit_reports_slack_when_no_quadratic_fits():
    X, Xdot = load_lasa("Snake").stacked()
    res = fit_convex(make("qf", 2), X, Xdot)
    assert res.total_slack > 1.0 and 0.0 < res.violated_share < 1.0


def test_convex_fit_requires_a_gram_form_family():
    with pytest.raises(MissingCapabilityError, match="not in Gram form.*fit methods"):
        fit_convex(make("ref", 2), np.ones((4, 2)), np.ones((4, 2)))
    with pytest.raises(InvalidInputError, match="eigenvalues"):
        make("qf", 2).set_gram_matrix(np.diag([1.0, 1e-5]))
