"""RK4 rollouts: accuracy against a closed-form solution, convergence reporting."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lyapcert.errors import DimensionError, InvalidInputError
from lyapcert.rollout import rollout


def linear(A):
    A = torch.as_tensor(A, dtype=torch.float64)
    return lambda x: x @ A.T


def test_rk4_matches_the_exact_solution_of_a_linear_system():
    A = np.array([[-0.5, 2.0], [-2.0, -0.5]])
    x0 = np.array([[1.0, 0.0], [0.0, 2.0]])
    ro = rollout(linear(A), x0, dt=0.01, t_max=2.0, tol=1e-9)
    from scipy.linalg import expm

    for i in range(2):
        t_end = ro.times[i][-1]
        exact = expm(A * t_end) @ x0[i]
        assert np.allclose(ro.paths[i][-1], exact, atol=1e-8)
    assert not ro.converged.any()  # 2 s is not enough to reach 1e-9


def test_convergence_stops_each_rollout_separately():
    ro = rollout(linear(-np.eye(2)), np.array([[1.0, 0.0], [10.0, 0.0]]), dt=0.01, t_max=20.0, tol=1e-2)
    assert ro.all_converged
    # |x(t)| = |x0| e^{-t}: crossing 1e-2 at t = ln(100) and ln(1000)
    assert abs(ro.times[0][-1] - np.log(100)) < 0.02 and abs(ro.times[1][-1] - np.log(1000)) < 0.02
    assert np.all(ro.final_distance <= 1e-2)


def test_an_unstable_system_is_reported_as_not_converged():
    ro = rollout(linear(np.diag([0.1, -1.0])), np.array([[1.0, 1.0]]), dt=0.05, t_max=5.0)
    assert not ro.all_converged and ro.final_distance[0] > 1.0


def test_bad_arguments():
    with pytest.raises(DimensionError):
        rollout(linear(-np.eye(2)), np.ones(2))
    with pytest.raises(InvalidInputError):
        rollout(linear(-np.eye(2)), np.ones((1, 2)), dt=0.0)
    with pytest.raises(InvalidInputError, match="non-finite"):
        rollout(lambda x: x * 1e300, np.ones((1, 2)), dt=1.0, t_max=10.0)
