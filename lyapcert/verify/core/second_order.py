"""The second-order Taylor form of :class:`~lyapcert.verify.core.bounds.Bounders`:
``F(c) + gradF(c) . d + d^T [H] d / 2`` (:func:`second_order_upper`), bounded both in the axes
of ``x`` and in the eigenbasis of each box's Hessian, where the evaluator proves ``F``, its
gradient and its Hessian defined and continuous on the box.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..interval import IntervalFunction, i_add, i_sq, i_sub, round_up_sum
from ..interval.ops import i_mul
from ..interval.rounding import round_up
from .norms import midpoints

#: ``second_order="auto"`` keeps a second-order form whose program is at most this many times
#: longer than the first-order function's, plus :data:`SECOND_ORDER_SIZE_SLACK` instructions (a
#: quadratic's constant Hessian is enclosed once and costs nothing per box; a network's third
#: derivatives cost ~20x its gradient, for little over the mean-value form).
SECOND_ORDER_SIZE_RATIO = 3.0
SECOND_ORDER_SIZE_SLACK = 2000
#: ... and is not even built (the Hessian graph of a long function takes seconds) for a
#: first-order function longer than this.
SECOND_ORDER_AUTO_MAX = 5000
#: A Hessian entry whose enclosure over the whole domain is this narrow (relative) is taken as a
#: constant (:class:`TaylorFunction`).
CONSTANT_WIDTH = 1e-9


# ------------------------------------------------------------------ the second-order form
def build_taylor(
    name: str, F: Any, x: Any, second_order: bool | str, first: IntervalFunction | None, domain: Any
) -> TaylorFunction | None:
    """The second-order form's functions of ``F`` (``second_order`` True), none (False), or
    (``"auto"``) those whose program is short beside ``first``'s."""
    if not second_order:
        return None
    if second_order == "auto" and first is not None and sum(first.op_counts.values()) > SECOND_ORDER_AUTO_MAX:
        return None
    t = TaylorFunction(name, F, x, domain)
    if (
        second_order == "auto"
        and first is not None
        and t.size > SECOND_ORDER_SIZE_RATIO * sum(first.op_counts.values()) + SECOND_ORDER_SIZE_SLACK
    ):
        return None
    return t


class TaylorFunction:
    """The interval functions of the second-order form of ``F`` (an SX expression of ``x``,
    built under :func:`~lyapcert.verify.core.problem.faithful_sx`): ``x -> (F, gradF)`` at the
    centres and the Hessian over the boxes, in plain intervals (the form itself removes the
    first-order dependency; affine forms of the large Hessian graph cost more than they
    tighten).

    Hessian entries that are constant on the whole ``domain`` (all of them for a quadratic) are
    enclosed once, over the domain box itself, when built: an enclosure over the domain holds on
    every box inside it, so this is sound whatever the graph; an entry is taken as constant
    where that enclosure is defined, continuous and narrower than :data:`CONSTANT_WIDTH`
    relative to its magnitude. (Without on-the-fly simplification a quadratic's Hessian is a
    long graph of ``0 * x`` terms, the same on every box.) Without a domain, only entries that
    do not depend on ``x`` at all are.
    """

    def __init__(self, name: str, F: Any, x: Any, domain: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        H, g = ca.hessian(F, x)
        H = ca.densify(H)
        self.n = n = x.numel()
        entries = [H[i, j] for j in range(n) for i in range(n)]  # column-major, as (n, n) order="F"
        self.varying = np.ones(n * n, dtype=bool)
        # the enclosures of the entries not varying (none: empty)
        self.const_lo, self.const_hi = np.zeros(0), np.zeros(0)
        if domain is not None:
            r = IntervalFunction(ca.Function(name + "_domain", [x], [ca.vertcat(*entries)]))(
                np.asarray(domain[0], dtype=float), np.asarray(domain[1], dtype=float)
            )
            lo, hi = r.lo[0][:, 0], r.hi[0][:, 0]
            ok = r.defined[0][:, 0] & r.continuous[0][:, 0] & np.isfinite(lo) & np.isfinite(hi)
            self.varying = ~(ok & (hi - lo <= CONSTANT_WIDTH * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))))
            self.const_lo, self.const_hi = lo[~self.varying], hi[~self.varying]
        else:
            self.varying = np.array([bool(ca.depends_on(e, x)) for e in entries])
            constant = [e for e, v in zip(entries, self.varying) if not v]
            if constant:
                r = IntervalFunction(ca.Function(name + "_const", [x], [ca.vertcat(*constant)])).point(np.zeros((n, 1)))
                ok = r.defined[0][:, 0] & r.continuous[0][:, 0]
                self.varying[np.flatnonzero(~self.varying)[~ok]] = True
                self.const_lo, self.const_hi = r.lo[0][ok, 0], r.hi[0][ok, 0]
        varying = [e for e, v in zip(entries, self.varying) if v]
        self.fn = IntervalFunction(ca.Function(name, [x], [F, g, ca.vertcat(*varying) if varying else ca.SX(0, 1)]))
        self.size = int(sum(self.fn.op_counts.values()))  # instructions evaluated per box

    def bounds(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of ``F`` on the boxes ``(B, n)`` from its second-order form,
        the tighter of the two coordinate choices (``-inf`` / ``inf`` where ``F``, its gradient
        or its Hessian may be undefined or discontinuous on the box)."""
        B, n = lo.shape
        c = midpoints(lo, hi)
        r = self.fn(np.concatenate([lo, c]).T, np.concatenate([hi, c]).T)
        ok = r.defined[0][0, B:] & r.defined[1][:, B:].all(axis=0)
        for k in range(3):
            ok &= r.defined[k][:, :B].all(axis=0) & r.continuous[k][:, :B].all(axis=0)
        H_lo, H_hi = np.empty((n * n, B)), np.empty((n * n, B))
        H_lo[self.varying], H_hi[self.varying] = r.lo[2][:, :B], r.hi[2][:, :B]
        if not self.varying.all():
            H_lo[~self.varying], H_hi[~self.varying] = self.const_lo[:, None], self.const_hi[:, None]
        H_lo, H_hi = H_lo.reshape(n, n, B, order="F"), H_hi.reshape(n, n, B, order="F")
        fc_lo, fc_hi = r.lo[0][0, B:], r.hi[0][0, B:]
        g_lo, g_hi = r.lo[1][:, B:], r.hi[1][:, B:]
        d_lo, d_hi = i_sub(lo.T, hi.T, c.T, c.T)
        lower = np.maximum(
            *(second_order_lower(fc_lo, g_lo, g_hi, H_lo, H_hi, d_lo, d_hi, rot) for rot in (False, True))
        )
        upper = np.minimum(
            *(second_order_upper(fc_hi, g_lo, g_hi, H_lo, H_hi, d_lo, d_hi, rot) for rot in (False, True))
        )
        return np.where(ok, lower, -np.inf), np.where(ok, upper, np.inf)


def second_order_upper(
    fc_hi: np.ndarray,
    g_lo: np.ndarray,
    g_hi: np.ndarray,
    H_lo: np.ndarray,
    H_hi: np.ndarray,
    d_lo: np.ndarray,
    d_hi: np.ndarray,
    rotate: bool,
) -> np.ndarray:
    """An upper bound of ``F`` on each box ``c + [d]`` from its second-order Taylor form.

    Arguments: ``fc_hi`` ``(B,)``, an upper bound of ``F(c)`` at the box's centre ``c``; ``g``
    ``(n, B)``, bounds of ``gradF(c)``; ``H`` ``(n, n, B)``, bounds of the Hessian of ``F``
    over the whole box; ``d`` ``(n, B)``, bounds of ``x - c`` over the box; ``rotate``: work
    in the eigenbasis of each box's midpoint Hessian rather than in the axes of ``x``.

    For ``F`` twice continuously differentiable on the box, Taylor's theorem with the integral
    remainder gives ``F(c + d) = F(c) + g . d + d^T H d / 2`` with ``H`` in the convex hull of
    the Hessians on the segment, so in ``[H]``. For any float matrix ``Q`` (``I``, or the
    eigenvectors of ``mid [H]``) and floats ``lambda_i``, with ``z = Q^T d``,

        g . d   = (Q^T g) . z + g^T E d,            E = I - Q Q^T (an interval matrix, ~1e-16),
        d^T H d = sum_i lambda_i z_i^2 + d^T R d,   R = [H] - Q diag(lambda) Q^T,

    exactly, without inverting ``Q``; ``z_i`` lies in ``[-zeta_i, zeta_i]``, ``zeta = |Q|^T w``
    (``w = max |d|``). Each coordinate's ``h_i z_i + lambda_i z_i^2 / 2`` (``h = Q^T g``) is
    maximised exactly over its interval (a parabola), and ``g^T E d + d^T R d / 2`` is bounded
    by interval arithmetic. For a quadratic ``F`` and ``Q`` its eigenbasis, ``E`` and ``R`` are
    rounding-sized and the bound is the maximum of ``F`` over the box ``Q^T [d]`` around
    ``Q^T c``: an ill-conditioned quadratic needs no smaller boxes than ``|x|^2``. Every step
    is rounded outward; the result is ``inf`` where an input is not finite.
    """
    n, B = g_lo.shape
    w = np.maximum(np.abs(d_lo), np.abs(d_hi))
    Q, lam = _rotation(H_lo, H_hi, rotate)
    h_lo, h_hi, zeta = np.zeros((n, B)), np.zeros((n, B)), np.zeros((n, B))
    for j in range(n):  # h = Q^T g, zeta = |Q|^T w
        pl, ph = i_mul(Q[j], Q[j], g_lo[j], g_hi[j])
        h_lo, h_hi = i_add(h_lo, h_hi, pl, ph)
        zeta = round_up_sum(zeta + round_up(np.abs(Q[j]) * w[j]))
    a = 0.5 * lam
    with np.errstate(all="ignore"):
        total = np.asarray(fc_hi, dtype=float) + 0.0
        for i in range(n):
            total = round_up_sum(
                total + np.maximum(_parabola_max(h_hi[i], a[i], zeta[i]), _parabola_max(-h_lo[i], a[i], zeta[i]))
            )
        total = round_up_sum(total + _remainder_upper(g_lo, g_hi, H_lo, H_hi, d_lo, d_hi, Q, 2.0 * a, rotate))
    return np.where(np.isnan(total), np.inf, total)


def second_order_lower(
    fc_lo: np.ndarray,
    g_lo: np.ndarray,
    g_hi: np.ndarray,
    H_lo: np.ndarray,
    H_hi: np.ndarray,
    d_lo: np.ndarray,
    d_hi: np.ndarray,
    rotate: bool,
) -> np.ndarray:
    """A lower bound of ``F`` on each box: minus :func:`second_order_upper` of ``-F``."""
    return -second_order_upper(-fc_lo, -g_hi, -g_lo, -H_hi, -H_lo, d_lo, d_hi, rotate)


def _rotation(H_lo: np.ndarray, H_hi: np.ndarray, rotate: bool) -> tuple[np.ndarray, np.ndarray]:
    """``Q`` ``(n, n, B)`` and ``lambda`` ``(n, B)``, floats (any choice is sound: the remainders
    absorb it): the eigen-decomposition of each symmetrised midpoint Hessian, or ``I`` and its
    diagonal."""
    n, _, B = H_lo.shape
    with np.errstate(all="ignore"):
        M = 0.5 * H_lo + 0.5 * H_hi
    M = np.where(np.isfinite(M), M, 0.0)
    if not rotate:
        return np.broadcast_to(np.eye(n)[:, :, None], (n, n, B)), np.stack([M[i, i] for i in range(n)])
    lam, vecs = np.linalg.eigh(np.moveaxis(0.5 * M + 0.5 * M.transpose(1, 0, 2), 2, 0))  # (B, n), (B, n, n)
    return np.ascontiguousarray(np.moveaxis(vecs, 0, 2)), np.ascontiguousarray(lam.T)


def _parabola_max(k: np.ndarray, a: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """An upper bound of ``max_{t in [0, zeta]} k t + a t^2`` (floats ``k``, ``a``; ``zeta >= 0``):
    the value at ``t = zeta`` when ``a >= 0`` (convex) or when the vertex ``t* = k / (2|a|)``
    lies beyond ``zeta``, else the vertex value ``k^2 / (4|a|)``; 0 (at ``t = 0``) at least."""
    _, kz_hi = i_mul(k, k, zeta, zeta)
    z2_lo, z2_hi = i_sq(zeta, zeta)
    _, az_hi = i_mul(a, a, z2_lo, z2_hi)
    at_end = round_up_sum(kz_hi + az_hi)
    m_lo, m_hi = i_mul(-2.0 * a, -2.0 * a, zeta, zeta)  # 2|a| zeta where a < 0 (doubling is exact)
    slope_lo, _ = i_sub(k, k, m_lo, m_hi)
    _, k2_hi = i_sq(k, k)
    vertex = round_up(k2_hi / (-4.0 * a))
    concave = np.where(k <= 0, 0.0, np.where(slope_lo >= 0, at_end, vertex))
    out = np.where(a >= 0, at_end, concave)
    finite = np.isfinite(k) & np.isfinite(-4.0 * a) & np.isfinite(zeta)
    return np.where(finite & ~np.isnan(out), np.maximum(out, 0.0), np.inf)


def _remainder_upper(g_lo, g_hi, H_lo, H_hi, d_lo, d_hi, Q, lam, rotate: bool) -> np.ndarray:
    """An upper bound of ``g^T E d + d^T R d / 2`` (:func:`second_order_upper`), by intervals;
    arrays ``(n, n, B)`` indexed ``[i, j]``."""
    n, B = g_lo.shape
    dd_lo, dd_hi = i_mul(d_lo[:, None], d_hi[:, None], d_lo[None, :], d_hi[None, :])
    sq_lo, sq_hi = i_sq(d_lo, d_hi)
    diag = np.arange(n)
    dd_lo[diag, diag], dd_hi[diag, diag] = sq_lo, sq_hi
    if rotate:
        s_lo, s_hi = np.zeros((n, n, B)), np.zeros((n, n, B))  # Q diag(lambda) Q^T
        e_lo, e_hi = np.zeros((n, n, B)), np.zeros((n, n, B))  # Q Q^T
        for k in range(n):
            ql, qh = i_mul(Q[:, None, k], Q[:, None, k], Q[None, :, k], Q[None, :, k])
            e_lo, e_hi = i_add(e_lo, e_hi, ql, qh)
            s_lo, s_hi = i_add(s_lo, s_hi, *i_mul(ql, qh, lam[k], lam[k]))
        eye = np.eye(n)[:, :, None]
        e_lo, e_hi = i_sub(eye, eye, e_lo, e_hi)
        ge_lo, ge_hi = i_mul(g_lo[:, None], g_hi[:, None], e_lo, e_hi)
        _, ged_hi = i_mul(ge_lo, ge_hi, d_lo[None, :], d_hi[None, :])
    else:
        s_lo = s_hi = np.zeros((n, n, B))
        s_lo[diag, diag] = lam
        ged_hi = np.zeros((n, n, B))
    r_lo, r_hi = i_sub(H_lo, H_hi, s_lo, s_hi)
    _, rdd_hi = i_mul(r_lo, r_hi, dd_lo, dd_hi)
    acc = np.zeros(B)
    for i in range(n):
        for j in range(n):
            acc = round_up_sum(acc + round_up(0.5 * rdd_hi[i, j]))
            acc = round_up_sum(acc + ged_hi[i, j])
    return acc
