"""Convex fitting of Gram-form energies by semidefinite programming (cvxpy + Clarabel).

For a family with ``V(x) = phi(x)^T G phi(x)`` (QF: ``phi = x``; SOS: ``phi`` = monomials),
``gradV(x) . xdot = 2 phi(x)^T G (J_phi(x) xdot)`` is *linear* in ``G``. lyapcert solves

    minimise    (1/N) sum_i s_i + mu |G - I|_F^2 / k
    subject to  2 phi_i^T G psi_i <= -gamma |x_i| + s_i,   s_i >= 0,       (every sample)
                G >= 2 eps I,   trace(G) = k,

with ``psi_i = J_phi(x_i) xdot_i / |xdot_i|`` (velocity *directions*, so that every sample
weighs alike whatever its speed), ``k = dim(phi)``, ``mu = regularisation`` (default 1e-6: it
only picks one optimum where the data leave several, e.g. samples on a line). The trace fixes the scale that the
decrease constraints leave free (doubling ``G`` would halve every violation). The solver's
status is checked (anything but optimal is an error that says which status); since interior
point tolerances can leave eigenvalues slightly below a bound, the SDP asks for ``2 eps`` and
the result is checked a posteriori against ``eps``, the family's own floor.
"""

from __future__ import annotations

import dataclasses
import time
from typing import cast

import numpy as np
import torch

from ..energies import Energy
from ..errors import LyapcertError, MissingCapabilityError
from .samples import training_samples


class ConvexFitError(LyapcertError, RuntimeError):
    """The SDP was infeasible, inaccurate or failed, or its result did not pass the check."""


@dataclasses.dataclass(frozen=True)
class ConvexFitResult:
    """What the SDP returned: the Gram matrix, its smallest eigenvalue, the total slack."""

    G: np.ndarray
    min_eigenvalue: float
    total_slack: float
    violated_share: float
    status: str
    seconds: float


def gram_decrease_features(energy: Energy, x: torch.Tensor, v: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """``(phi(x_i), J_phi(x_i) v_i)`` for every sample.

    The Jacobian-vector product is taken by the double-vjp trick (``J v = d/du (J^T u) . v``),
    which needs only reverse mode.
    """
    with torch.enable_grad():
        xg = x.detach().requires_grad_(True)
        phi = energy.gram_features(xg)
        u = torch.zeros_like(phi, requires_grad=True)
        (jt_u,) = torch.autograd.grad(phi, xg, grad_outputs=u, create_graph=True)
        (psi,) = torch.autograd.grad(jt_u, u, grad_outputs=v)
    return phi.detach().numpy(), psi.detach().numpy()


def fit_convex(
    energy: Energy,
    positions: np.ndarray,
    velocities: np.ndarray,
    *,
    gamma: float = 1e-2,
    regularisation: float = 1e-6,
    solver: str = "CLARABEL",
) -> ConvexFitResult:
    """Fit a Gram-form ``energy`` in place by the SDP above; see the module docstring."""
    import cvxpy as cp

    if "convex" not in type(energy).fit_methods:
        raise MissingCapabilityError(
            f"{type(energy).__name__} is not in Gram form, so it cannot be fitted by convex optimisation; "
            f"its fit methods are {type(energy).fit_methods}"
        )
    x, v = training_samples(positions, velocities, energy.dim, torch.float64)  # the SDP is solved in float64
    speed = v.norm(dim=-1)
    moving = speed > 0
    x, v = x[moving], v[moving] / speed[moving, None]
    phi, psi = gram_decrease_features(energy, x, v)
    k = phi.shape[1]
    eps = float(energy.eps)  # type: ignore[arg-type]  # the Gram family's floor, a plain attribute (Module.__getattr__ types it Tensor | Module)
    start = time.perf_counter()
    G = cp.Variable((k, k), symmetric=True)
    s = cp.Variable(phi.shape[0], nonneg=True)
    # 2 phi^T G psi = sum_jk G_jk (phi_j psi_k + psi_j phi_k) for symmetric G.
    lhs = cp.sum(cp.multiply(phi @ G, psi), axis=1) * 2
    constraints = [lhs <= -gamma * x.norm(dim=-1).numpy() + s, G >> 2 * eps * np.eye(k), cp.trace(G) == k]
    # A small pull towards the identity makes the optimum unique: data that leave directions of
    # G unconstrained (samples on a line, say) otherwise make the SDP degenerate.
    objective = cp.sum(s) / phi.shape[0] + regularisation * cp.sum_squares(G - np.eye(k)) / k
    problem = cp.Problem(cp.Minimize(objective), constraints)
    try:
        problem.solve(solver=solver)
    except cp.error.SolverError as exc:
        raise ConvexFitError(f"{solver} failed on the {k}x{k} SDP with {phi.shape[0]} samples: {exc}") from exc
    if problem.status != cp.OPTIMAL:
        raise ConvexFitError(f"{solver} returned status {problem.status!r} (expected 'optimal') on the {k}x{k} SDP")
    value = cast(np.ndarray, G.value)  # set: the solve above was optimal
    Gv = 0.5 * (value + value.T)
    low = float(np.linalg.eigvalsh(Gv).min())
    if not low > eps:
        raise ConvexFitError(f"the SDP solution has smallest eigenvalue {low:.3g}, not above the floor eps = {eps:g}")
    energy.set_gram_matrix(Gv)
    slack = np.asarray(s.value)
    return ConvexFitResult(
        Gv, low, float(slack.sum()), float(np.mean(slack > 1e-9)), problem.status, time.perf_counter() - start
    )
