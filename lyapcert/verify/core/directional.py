"""A directional lower bound of ``|gradV|`` on a box, for the Eq. 9 route of :func:`~lyapcert.verify.certify`.

For any direction ``u != 0`` and any point ``x``, Cauchy-Schwarz gives

    |gradV(x)| |u| >= u . gradV(x),   so   |gradV(x)|^2 >= (u . gradV(x))^2 / |u|^2   where u . gradV(x) > 0.

``u . gradV(x)`` is the directional derivative of ``V`` along ``u``, which CasADi's forward mode
(``casadi.jtimes(V, x, u)``) writes as one tangent pass over ``V``'s graph: for each box it
is enclosed by the interval evaluator with ``u`` a *parameter* (a point, no noise symbol; see
:class:`~lyapcert.verify.IntervalFunction`), with affine forms or plain intervals. The
tangent graph is about as long as ``V``'s, and far tighter than the reverse-mode gradient's
componentwise enclosure, whose ``sum_i mig(gradV_i)^2`` is 0 as soon as one component's
interval holds 0 (every box where ``gradV`` is not nearly parallel to an axis, in n-D).

``u`` is chosen per box, in float64, as the midpoint of the point enclosure of
``casadi.gradient(V)`` at the box's centre (the direction that maximises the bound there),
scaled by a power of two (exact) so that its largest entry is in ``[1, 2)``. Any ``u`` is
sound: the choice only decides how tight the bound is.

**What is enclosed, in floating point.** With ``[d_lo, d_hi]`` the evaluator's enclosure of
the tangent graph on the box (outward rounded, for its value in real arithmetic at every
point of the box where it is defined; the box counts only where it is defined everywhere)
and ``d_lo > 0``: ``(u . gradV(x))^2 >= d_lo^2 >= sq_lo`` (the square rounded down), and
``|u|^2 <= nrm_hi``, the sum of the squares of the float entries of ``u`` with every square and
every partial sum rounded up; so ``|gradV(x)|^2 >= sq_lo / nrm_hi``, rounded down
(:func:`directional_grad_sq_lower`). Each rounding goes the way that makes the bound smaller.

The tangent graph's value is ``sum_i u_i dV/dx_i`` with the same local partial derivatives as
the reverse-mode graph of ``casadi.gradient(V)`` (CasADi differentiates each operation by the
same rule in both modes), so the directional bound holds wherever the componentwise one
does: on the Eq. 9 route ``V`` is C1 (:mod:`lyapcert.verify.core.preconditions`).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..interval import IntervalFunction, round_up_sum
from ..interval.ops import i_sq
from ..interval.rounding import round_down
from .norms import midpoints


def directional_grad_sq_lower(d_lo: np.ndarray, u: np.ndarray) -> np.ndarray:
    """A lower bound of ``|g|^2`` from ``u . g >= d_lo`` (Cauchy-Schwarz), per column.

    Arguments: ``d_lo`` ``(B,)``, a lower bound of ``u . g``; ``u`` ``(n, B)``, float
    directions. Returns ``d_lo^2 / |u|^2`` rounded down where ``d_lo > 0`` and ``u`` is
    finite and nonzero, else 0 (no information): ``d_lo^2`` rounded down, ``|u|^2`` rounded up
    (each square and each partial sum), the quotient rounded down."""
    nrm = np.zeros(u.shape[1])
    for i in range(u.shape[0]):
        _, sq_hi = i_sq(u[i], u[i])
        nrm = round_up_sum(nrm + sq_hi)
    d = np.where(d_lo > 0, d_lo, 0.0)
    sq_lo, _ = i_sq(d, d)
    with np.errstate(all="ignore"):
        q = round_down(sq_lo / nrm)
    ok = (d_lo > 0) & (nrm > 0) & np.isfinite(nrm) & np.isfinite(q)
    return np.where(ok, np.maximum(q, 0.0), 0.0)


def scaled_directions(G_lo: np.ndarray, G_hi: np.ndarray) -> np.ndarray:
    """Float directions ``(n, B)``: the midpoints of the gradient enclosures, each column
    scaled by a power of two (exact) to a largest entry in ``[1, 2)``; 0 where not finite."""
    with np.errstate(all="ignore"):
        g = 0.5 * G_lo + 0.5 * G_hi
    g = np.where(np.isfinite(g), g, 0.0)
    m = np.abs(g).max(axis=0)
    _, e = np.frexp(np.where(m > 0, m, 1.0))
    return np.ldexp(g, (1 - e)[None, :])


#: :meth:`DirectionalBound.grad_sq_lower` tries every box of a width class until this many
#: were tried, then all of them while at least :data:`PAYING_RATE` of the tries proved what
#: was needed, else one box in :data:`PROBE_EVERY` (so that a class where it starts to pay is
#: noticed).
PROBE_FIRST, PAYING_RATE, PROBE_EVERY = 64, 0.02, 16


class DirectionalBound:
    """``|gradV|^2`` bounded below on boxes from the tangent pass along the gradient at the
    centre (module docstring).

    ``V``: an SX expression of ``x`` (built under
    :func:`~lyapcert.verify.core.problem.faithful_sx`); ``affine``: the tangent pass with
    affine forms (tighter on small boxes) or plain intervals.

    The pass costs about what the energy's does, and on wide boxes (or for an energy whose
    structural bound already does the work, as REF's) it proves nothing; so
    :meth:`grad_sq_lower` keeps, per width class of the boxes (``floor(log2)`` of the widest
    side), how often it proved what was needed, and skips the classes where it does not pay
    but for probes (:data:`PROBE_FIRST`, :data:`PAYING_RATE`, :data:`PROBE_EVERY`). Skipping
    a box only gives it no bound (0): the choice is about cost, never about soundness."""

    def __init__(self, V: Any, x: Any, affine: bool) -> None:
        n = x.numel()
        u = ca.SX.sym("u", n)
        tangent = ca.jtimes(V, x, u)
        self.tangent = IntervalFunction(ca.Function("certify_dV", [x, u], [tangent]), affine=affine, parameters=(1,))
        self.gradient = IntervalFunction(ca.Function("certify_gradV_centre", [x], [ca.gradient(V, x)]))
        self.size = int(sum(self.tangent.op_counts.values()))
        self.tried: dict[int, int] = {}  # width class -> boxes tried
        self.paid: dict[int, int] = {}  # width class -> boxes where the bound exceeded the need

    def grad_sq_lower(self, lo: np.ndarray, hi: np.ndarray, need: np.ndarray) -> np.ndarray:
        """:meth:`bounds` on the boxes of the width classes where it pays (and on probes), 0 on
        the others; ``need``: what the bound must exceed on each box to be of use."""
        with np.errstate(divide="ignore"):
            cls = np.floor(np.log2(np.max(hi - lo, axis=1))).astype(np.int64)
        out = np.zeros(lo.shape[0])
        take = np.zeros(lo.shape[0], dtype=bool)
        for k in np.unique(cls):
            rows = np.flatnonzero(cls == k)
            t, p = self.tried.get(int(k), 0), self.paid.get(int(k), 0)
            if t < PROBE_FIRST or p >= PAYING_RATE * t:
                take[rows] = True
            else:
                take[rows[(np.arange(rows.size) + t) % PROBE_EVERY == 0]] = True
        if take.any():
            out[take] = self.bounds(lo[take], hi[take])[0]
            for k, ok in zip(cls[take], out[take] > need[take]):
                self.tried[int(k)] = self.tried.get(int(k), 0) + 1
                self.paid[int(k)] = self.paid.get(int(k), 0) + int(ok)
        return out

    def bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """On the boxes ``(B, n)``: a lower bound of ``|gradV|^2`` (0 where none) and the
        lower bound of ``u . gradV`` it came from (``-inf`` where the tangent is undefined)."""
        c = midpoints(lo, hi)
        g = self.gradient(c.T, c.T)
        u = scaled_directions(g.lo[0], g.hi[0])
        r = self.tangent([lo.T, u], [hi.T, u])
        d_lo = np.where(r.defined[0][0], r.lo[0][0], -np.inf)
        return directional_grad_sq_lower(d_lo, u), d_lo
