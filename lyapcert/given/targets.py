"""The Zubov-type target: the cost-to-go ``J(x) = int_0^inf |x(t)|^2 dt`` by simulation.

For an asymptotically stable equilibrium with region of attraction ``R``, ``J`` is finite
exactly on ``R`` (for a hyperbolic equilibrium; it tends to ``inf`` at the boundary of ``R``,
where trajectories stay near the boundary for ever longer), and along every trajectory in ``R``

    d/dt J(x(t)) = -|x(t)|^2,    so    d/dt log(1 + J) = -|x|^2 / (1 + J) < 0   off 0.

``T = log(1 + J)`` is therefore a Lyapunov function on ``R`` whose sublevel sets ``{T <= l}``
exhaust ``R`` as ``l`` grows (Zubov's construction up to the monotone change ``W = 1 -
exp(-J)``, which saturates at 1 near the boundary, where a fit cannot resolve it; ``log(1 +
J)`` grows there instead, so a network can follow the level sets near ``dR``).

:func:`cost_to_go` integrates the field with the classical fourth-order Runge-Kutta scheme
(fixed step ``dt``, vectorised over all points, float64) and the trapezoid rule for ``J``. A
trajectory is stopped

* converged, once ``|x| <= r_tail``, with the tail ``x^T P x`` added, ``P`` of the
  linearisation ``A^T P + P A = -I`` (exact for the linear part: ``int |x|^2 = x0^T P x0``);
  without a Hurwitz ``A`` (e.g. a cubic decay) the trajectory runs to the horizon and no tail
  is added (``J`` is then an underestimate there, as the sampled target may be);
* escaped, with ``J = inf``, once ``|x| > blow`` or ``J >= j_max`` (the target is clipped
  there anyway);
* at the horizon, with its ``J`` so far plus the tail where ``|x| <= 100 r_tail``, else ``inf``
  (never converging in the time allowed: counted outside).

A linear field (``f(x) = A x`` at every sample, to rounding: :func:`is_linear`) with ``A``
Hurwitz has the closed form ``J(x) = x^T P x``, exact, used instead of the simulation
(``exact_linear``): fossil's ``hi_ord_4`` has ``rho(A) ~ 4000``, so RK4 would need ``dt =
2.5e-4`` and 160 000 steps for the 40 s horizon per sample.

This is a training target, not a proof: its accuracy only shapes the network, which the
interval verifier then proves or refutes on its own.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import solve_continuous_lyapunov


def lyapunov_tail(A: np.ndarray) -> np.ndarray | None:
    """``P`` with ``A^T P + P A = -I`` when ``A`` is Hurwitz (else None): ``int |x|^2 = x^T P x``."""
    if not np.all(np.isfinite(A)) or np.max(np.linalg.eigvals(A).real) >= -1e-9:
        return None
    P = solve_continuous_lyapunov(A.T, -np.eye(A.shape[0]))
    return 0.5 * (P + P.T)


def rk4_step(f: Callable[[np.ndarray], np.ndarray], X: np.ndarray, dt: float) -> np.ndarray:
    k1 = f(X)
    k2 = f(X + 0.5 * dt * k1)
    k3 = f(X + 0.5 * dt * k2)
    k4 = f(X + dt * k3)
    return X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def default_step(A: np.ndarray, dt: float) -> float:
    """``dt``, shortened to ``1 / rho(A)`` for a stiff linearisation (RK4 is stable for ``|dt
    lambda| < 2.78`` on the real axis)."""
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if np.all(np.isfinite(A)) else 0.0
    return min(dt, 1.0 / rho) if rho > 0 else dt


def is_linear(f: Callable[[np.ndarray], np.ndarray], X: np.ndarray, A: np.ndarray, rtol: float = 1e-9) -> bool:
    """Whether ``f(x) = A x`` at every row of ``X`` up to ``rtol`` times ``|A| |x|`` (rounding),
    and at ``2 x`` (a field that is linear only on the samples' scale is not)."""
    if X.size == 0 or not np.all(np.isfinite(A)):
        return False
    for Z in (X, 2.0 * X):
        scale = np.abs(Z) @ np.abs(A).T
        if not np.all(np.abs(f(Z) - Z @ A.T) <= rtol * scale + 1e-300):
            return False
    return True


def cost_to_go(
    f: Callable[[np.ndarray], np.ndarray],
    X: np.ndarray,
    A: np.ndarray,
    dt: float = 0.01,
    horizon: float = 40.0,
    blow: float = 10.0,
    j_max: float = 1e3,
    exact_linear: bool = True,
) -> np.ndarray:
    """``J(x)`` for each row of ``X`` (module docstring); ``inf`` outside the region found.
    ``exact_linear``: the closed form ``x^T P x`` for a linear field with ``A`` Hurwitz."""
    P = lyapunov_tail(A)
    if exact_linear and P is not None and is_linear(f, np.asarray(X, dtype=np.float64), A):
        X = np.asarray(X, dtype=np.float64)
        return np.einsum("ij,jk,ik->i", X, P, X)
    dt = default_step(A, dt)
    r_tail = 1e-3 * max(1.0, float(np.max(np.abs(X))) if X.size else 1.0)
    X = np.array(X, dtype=np.float64)
    J = np.zeros(len(X))
    alive = np.arange(len(X))
    q0 = (X**2).sum(-1)
    for _ in range(int(np.ceil(horizon / dt))):
        if alive.size == 0:
            break
        Xn = rk4_step(f, X[alive], dt)
        q1 = (Xn**2).sum(-1)
        J[alive] += 0.5 * dt * (q0[alive] + q1)
        X[alive], q0[alive] = Xn, q1
        bad = ~np.isfinite(q1) | (q1 > blow**2) | (J[alive] >= j_max)
        J[alive[bad]] = np.inf
        done = np.zeros_like(bad)
        if P is not None:
            done = ~bad & (q1 <= r_tail**2)
            idx = alive[done]
            J[idx] += np.einsum("ij,jk,ik->i", X[idx], P, X[idx])
        alive = alive[~bad & ~done]
    if alive.size:
        near = q0[alive] <= (100 * r_tail) ** 2
        tail = np.zeros(alive.size) if P is None else np.einsum("ij,jk,ik->i", X[alive], P, X[alive])
        J[alive] = np.where(near, J[alive] + tail, np.inf)
    return J


def zubov_rate(X: np.ndarray, J: np.ndarray, j_lo: float, j_hi: float) -> float | None:
    """The rate ``alpha`` of the Zubov target ``1 - exp(-alpha J)`` that is linear in the
    distance to the region's boundary: near a hyperbolic boundary (a repelling cycle, a
    saddle's stable manifold) ``J ~ s log(1 / dist)``, so ``exp(-J / s) ~ dist``. ``s`` is the
    least-squares slope of ``J`` against ``-log(dist)`` over the samples with ``j_lo <= J <=
    j_hi`` (``dist``: to the nearest sample with ``J`` infinite); ``alpha = 1 / s``. None when
    there are too few such samples or no sample outside, or the slope is not positive."""
    from scipy.spatial import cKDTree

    out = ~np.isfinite(J)
    band = np.isfinite(J) & (J >= j_lo) & (J <= j_hi)
    if out.sum() < 10 or band.sum() < 50:
        return None
    dist, _ = cKDTree(X[out]).query(X[band], k=1)
    keep = dist > 0
    if keep.sum() < 50:
        return None
    u, j = -np.log(dist[keep]), J[band][keep]
    slope = float(np.polyfit(u, j, 1)[0])
    return 1.0 / slope if np.isfinite(slope) and slope > 0 else None


class Target:
    """The training target ``T = phi(min(J, j_clip))`` and its rate ``phi'`` (so that ``d/dt T =
    -phi'(J) |x|^2`` along a trajectory in the region, as ``d/dt J = -|x|^2``).

    * ``"log"``: ``phi(J) = log(1 + J)``, ``phi' = 1 / (1 + J)``; grows without bound towards
      the boundary, like ``log log(1 / dist)``, with a gradient singular like ``1 / dist``;
    * ``"zubov"``: ``phi(J) = 1 - exp(-alpha J)`` (Zubov's transform), ``phi' = alpha exp(-alpha
      J)``; with ``alpha`` from :func:`zubov_rate`, ``1 - phi ~ dist`` near the boundary: a
      function a smooth network can follow up to it. Both have the same level sets."""

    def __init__(self, kind: str, alpha: float = 1.0) -> None:
        if kind not in ("log", "zubov"):
            raise ValueError(f"target: expected 'log' or 'zubov', got {kind!r}")
        if not (np.isfinite(alpha) and alpha > 0):
            raise ValueError(f"target: expected a finite alpha > 0, got {alpha!r}")
        self.kind, self.alpha = kind, float(alpha)

    def value(self, J: np.ndarray | float) -> np.ndarray:
        J = np.asarray(J, dtype=np.float64)
        return np.log1p(J) if self.kind == "log" else -np.expm1(-self.alpha * J)

    def rate(self, J: np.ndarray | float) -> np.ndarray:
        J = np.asarray(J, dtype=np.float64)
        return 1.0 / (1.0 + J) if self.kind == "log" else self.alpha * np.exp(-self.alpha * J)


def cost_to_go_gradient(
    J_of: Callable[[np.ndarray], np.ndarray], X: np.ndarray, J: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(G, ok)``: ``gradJ`` at the rows of ``X`` by central differences of the simulated
    cost-to-go ``J_of`` (the derivative of the discrete RK4 map that :func:`cost_to_go` sums,
    to ``O(h^2)``; ``J = J_of(X)`` given), and the rows where it can be trusted.

    A row is kept (``ok``) when ``J`` and every neighbour ``J(x +- h e_k)`` are finite and every
    second difference is at most a tenth of the first differences' norm, ``|J+ - 2 J + J-| <=
    0.1 |J+ - J-| + 1e-9 (1 + J)`` (``|.|`` over ``k``): a trajectory that stops at another RK4
    step (its tail added a step earlier or later) or at the clip makes ``J`` jump by more than
    its slope moves it, and a difference across the jump is not a derivative. Rows not kept
    get ``G = 0``. Costs ``2 n`` simulations of ``X``."""
    X = np.asarray(X, dtype=np.float64)
    J = np.asarray(J, dtype=np.float64)
    n = X.shape[1]
    first, second = np.zeros_like(X), np.zeros_like(X)
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        Jp, Jm = J_of(X + e), J_of(X - e)
        with np.errstate(invalid="ignore"):
            first[:, k], second[:, k] = Jp - Jm, Jp - 2.0 * J + Jm
    with np.errstate(invalid="ignore"):
        size = np.linalg.norm(first, axis=1)
        ok = np.isfinite(J) & np.all(np.isfinite(first), axis=1) & np.all(np.isfinite(second), axis=1)
        ok &= np.max(np.abs(second), axis=1) <= 0.1 * size + 1e-9 * (1.0 + np.abs(J))
    G = np.where(ok[:, None], first / (2.0 * h), 0.0)
    return G, ok
