"""Proved critical points of ``V``: a refutation of ``Vdot < 0`` that no sample can give.

Where ``gradV(x*) = 0`` at some ``x*`` outside the ball, ``Vdot(x*) = gradV(x*) . f(x*) = 0`` for
any field finite at ``x*``, so the decrease condition fails there -- but at a point no float64
sample hits: at the float iterate next to it ``|gradV| ~ 1e-17`` and ``Vdot`` has either sign.
A branch and bound that relies on sampled counterexamples leaves such a box open forever
(2-D SOS default of stacked LASA: 355 000 boxes open at depth 49 around ``x* = (0.70397,
0.00018765)``, a second local minimum of ``V``). Interval Newton turns the float iterate into
a proof.

**Krawczyk's test.** For ``F = gradV``, continuously differentiable on a box ``X``, a point
``x~`` in ``X`` and any real matrix ``Y``,

    K(X) = x~ - Y F(x~) + (I - Y [F'](X)) (X - x~),

with ``[F'](X)`` an interval enclosure of the Hessian over ``X``. If ``K(X)`` lies in the
interior of ``X``, then ``F`` has exactly one zero in ``X`` (Krawczyk 1969; Moore, Kearfott
and Cloud, *Introduction to Interval Analysis*, 2009, Thm. 8.2; every ``F(x) - F(x~)`` is
``[F'] (x - x~)`` for a matrix of ``[F'](X)`` by the mean-value theorem componentwise, and
``x -> x - Y F(x)`` then maps ``X`` into ``K(X)``, so Brouwer gives a fixed point; the
strict inclusion gives ``Y`` and ``[F']`` nonsingular and uniqueness). ``F(x~)`` and ``[F'](X)``
are the outward-rounded evaluator's enclosures (:class:`~lyapcert.verify.interval.
IntervalFunction`), taken only where every entry is defined and continuous on ``X``; every
product and sum of ``K`` is an interval operation rounded outward; ``Y`` is the float inverse of
the Hessian at ``x~`` (any matrix is allowed: it only decides whether the test succeeds).

``x~`` comes from Newton steps in float64 on the twin's ``gradV`` and Hessian, started at the
centres of the boxes the search left open with the smallest lower bound of ``|gradV|^2``; ``X``
is the cube of half-width ``max(4 |Y F(x~)|_inf, 1e-9 (1 + |x~|_inf))`` around it. The zero is
reported only where ``X`` lies in the domain and outside the closed ball (``|x| > r_min`` on
all of ``X``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import casadi as ca
import numpy as np

from ..interval import IntervalFunction, i_add, i_sub
from ..interval.ops import i_mul
from .norms import box_near_norm
from .problem import faithful_sx
from .report_base import Record, numbers, record

#: Newton steps from each start, and the starts tried.
NEWTON_STEPS = 30
MAX_STARTS = 16


@record
class ProvedCriticalPoint(Record):
    """A box ``[box_lo, box_hi]`` in which ``gradV`` has exactly one zero, proved by Krawczyk's
    test (module docstring); ``point``: the float64 Newton iterate inside it, ``V`` and
    ``grad_norm`` (``|gradV|``) there."""

    point: list[float] = numbers()
    box_lo: list[float] = numbers()
    box_hi: list[float] = numbers()
    V: float = numbers()
    grad_norm: float = numbers()

    def describe(self) -> str:
        pt = ", ".join(f"{p:.6g}" for p in self.point)
        width = max(h - lo for lo, h in zip(self.box_lo, self.box_hi))
        return (
            f"gradV = 0 at a point of the box of width {width:.2g} around x = ({pt}) (V = {self.V:.6g}; "
            "proved by Krawczyk's interval Newton test), where Vdot = gradV . f = 0"
        )


@dataclasses.dataclass
class CriticalPointProver:
    """The functions of the test for the twin's ``V`` (an SX expression of ``x``): ``gradV`` at
    points and the Hessian over boxes (outward-rounded enclosures), and both in float64 for the
    Newton steps."""

    grad: IntervalFunction
    hess: IntervalFunction
    newton: Any
    n: int

    @classmethod
    def build(cls, V: Any, x: Any) -> CriticalPointProver:
        with faithful_sx():
            g = ca.gradient(V, x)
            H = ca.jacobian(g, x)
        return cls(
            grad=IntervalFunction(ca.Function("crit_grad", [x], [g])),
            hess=IntervalFunction(ca.Function("crit_hess", [x], [ca.reshape(H, -1, 1)])),
            newton=ca.Function("crit_newton", [x], [g, H, V]),
            n=int(x.numel()),
        )

    def polish(self, x0: np.ndarray) -> np.ndarray | None:
        """Newton steps on ``gradV = 0`` from ``x0``; ``None`` where they fail (singular,
        non-finite)."""
        x = np.asarray(x0, dtype=float).copy()
        for _ in range(NEWTON_STEPS):
            g, H, _ = (np.array(a, dtype=float) for a in self.newton(x))
            try:
                step = np.linalg.solve(H, g.ravel())
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(step)):
                return None
            x = x - step
            if np.linalg.norm(step) <= 1e-15 * (1.0 + np.linalg.norm(x)):
                break
        return x

    def krawczyk(self, xt: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The box ``X`` around ``xt`` in which ``gradV`` has exactly one zero, or ``None``."""
        n = self.n
        g, H, _ = (np.array(a, dtype=float) for a in self.newton(xt))
        try:
            Y = np.linalg.inv(H)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(Y)):
            return None
        r = max(4.0 * float(np.max(np.abs(Y @ g.ravel()))), 1e-9 * (1.0 + float(np.max(np.abs(xt)))))
        X_lo, X_hi = xt - r, xt + r
        Fg = self.grad.point(xt[:, None])
        Fh = self.hess(X_lo[:, None], X_hi[:, None])
        if not (Fg.defined[0].all() and Fh.defined[0].all() and Fh.continuous[0].all()):
            return None
        g_lo, g_hi = Fg.lo[0][:, 0], Fg.hi[0][:, 0]
        H_lo = Fh.lo[0][:, 0].reshape(n, n, order="F")
        H_hi = Fh.hi[0][:, 0].reshape(n, n, order="F")
        d_lo, d_hi = i_sub(X_lo, X_hi, xt, xt)
        K_lo, K_hi = xt.copy(), xt.copy()
        for i in range(n):
            # - (Y F(x~))_i
            yg = _dot(Y[i], Y[i], g_lo, g_hi)
            # ((I - Y [H]) d)_i = sum_k (delta_ik - sum_j Y_ij [H_jk]) [d_k]
            m_lo, m_hi = np.zeros(n), np.zeros(n)
            for k in range(n):
                s = _dot(Y[i], Y[i], H_lo[:, k], H_hi[:, k])
                e = 1.0 if i == k else 0.0
                m_lo[k], m_hi[k] = i_sub(np.array(e), np.array(e), np.array(s[0]), np.array(s[1]))
            md = _dot(m_lo, m_hi, d_lo, d_hi)
            lo_i, hi_i = i_sub(np.array(xt[i]), np.array(xt[i]), np.array(yg[0]), np.array(yg[1]))
            K_lo[i], K_hi[i] = i_add(lo_i, hi_i, np.array(md[0]), np.array(md[1]))
        if np.all(K_lo > X_lo) and np.all(K_hi < X_hi):
            return X_lo, X_hi
        return None


def _dot(a_lo: np.ndarray, a_hi: np.ndarray, b_lo: np.ndarray, b_hi: np.ndarray) -> tuple[float, float]:
    """``sum_j [a_j] [b_j]``, rounded outward."""
    p_lo, p_hi = i_mul(a_lo, a_hi, b_lo, b_hi)
    s_lo, s_hi = np.array(0.0), np.array(0.0)
    for j in range(p_lo.size):
        s_lo, s_hi = i_add(s_lo, s_hi, np.array(p_lo[j]), np.array(p_hi[j]))
    return float(s_lo), float(s_hi)


def proved_critical_points(
    prover: CriticalPointProver,
    starts: np.ndarray,
    domain: tuple[np.ndarray, np.ndarray],
    r_min: float,
) -> list[ProvedCriticalPoint]:
    """Critical points of ``V`` proved (module docstring) from the float starts ``(k, n)``, one
    per distinct box, inside ``domain`` and off the closed ball ``|x| <= r_min``."""
    lo_dom, hi_dom = (np.asarray(a, dtype=float) for a in domain)
    found: list[ProvedCriticalPoint] = []
    for x0 in starts[:MAX_STARTS]:
        xt = prover.polish(x0)
        if xt is None or not np.all(np.isfinite(xt)):
            continue
        if any(np.all(xt >= np.array(p.box_lo)) and np.all(xt <= np.array(p.box_hi)) for p in found):
            continue
        box = prover.krawczyk(xt)
        if box is None:
            continue
        X_lo, X_hi = box
        inside = np.all(X_lo >= lo_dom) and np.all(X_hi <= hi_dom)
        off_ball = float(box_near_norm(X_lo[None], X_hi[None])[0]) > r_min
        if not (inside and off_ball):
            continue
        g, _, V = (np.array(a, dtype=float) for a in prover.newton(xt))
        found.append(
            ProvedCriticalPoint(
                point=xt.tolist(),
                box_lo=X_lo.tolist(),
                box_hi=X_hi.tolist(),
                V=float(V.ravel()[0]),
                grad_norm=float(np.linalg.norm(g)),
            )
        )
    return found
