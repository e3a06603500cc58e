"""Sound lower bounds of a VNN-LIB property's output constraints on boxes of inputs.

Each constraint of the property is a row ``g(x) = sum_j a_j y_j(x) + c <= 0`` (or ``< 0``) with
exact rational ``a_j`` and ``c`` (:class:`~lyapcert.verify.vnnlib.parse.Row`) and ``y`` the
network's real-arithmetic function of its float64 weights (:func:`~lyapcert.verify.from_onnx`).
:class:`RowBounds` builds, under :func:`~lyapcert.verify.core.problem.faithful_sx`, one CasADi
function ``x -> (G(x), y(x))`` with ``G_k = sum_j fl(a_kj) y_j`` (``fl``: the nearest float64)
and encloses it with :class:`~lyapcert.verify.IntervalFunction`, outward rounded, twice: with
plain intervals and with first-order affine forms (whose shared noise symbols cancel the
dependency between ``y_1 - y_0`` when both are the same function of ``x``), keeping the larger
lower bound of the two (each encloses the same real number, so their intersection does). The
row's real lower bound on a box is then

    lower(g) = down(down(lower(G) + down(c)) - up(sum_j up(|a_j - fl(a_j)|) * up(mag(y_j))))

with ``down(c)`` the largest float64 ``<= c``, ``|a_j - fl(a_j)|`` computed exactly and rounded
up, ``mag(y_j) = max(|lo|, |hi|)`` of the tighter enclosure of ``y_j``, every float operation
rounded outward by :mod:`~lyapcert.verify.interval.rounding` (``a_j y_j = fl(a_j) y_j + (a_j -
fl(a_j)) y_j``, and the second term is at most the correction in absolute value). A bound
counts only where the evaluator proves every entry it reads *defined* on the box
(:attr:`~lyapcert.verify.interval.evaluator.IntervalResult.defined`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import casadi as ca
import numpy as np

from ...errors import VnnlibError
from ..core.problem import faithful_sx
from ..interval import IntervalFunction, i_dot, i_sub, round_down_sum, round_up_sum
from ..interval.rounding import round_up
from .parse import Row


def float_down(q: Fraction, what: str) -> float:
    """The largest float64 ``<= q``."""
    v = _float(q, what)
    return math.nextafter(v, -math.inf) if Fraction(v) > q else v


def float_up(q: Fraction, what: str) -> float:
    """The smallest float64 ``>= q``."""
    v = _float(q, what)
    return math.nextafter(v, math.inf) if Fraction(v) < q else v


def _float(q: Fraction, what: str) -> float:
    try:
        v = float(q)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v) or abs(v) == np.finfo(np.float64).max:
        raise VnnlibError(f"VNN-LIB: {what} = {float(q) if abs(q) < 10**300 else q!s:.40} is beyond float64's range")
    return v


class RowBounds:
    """Lower bounds of the rows ``rows`` of a network ``fn`` (``R^n -> R^m``) on boxes."""

    def __init__(self, fn: Any, rows: Sequence[Row], mean_value: bool = True) -> None:
        self.mean_value = bool(mean_value)
        self.n, self.m, self.K = int(fn.numel_in()), int(fn.numel_out()), len(rows)
        self.strict = np.array([r.strict for r in rows], dtype=bool)
        A = [[float(a) for a in r.coeffs] for r in rows]
        self.A = np.array(A, dtype=float).reshape(self.K, self.m)
        self.const_down = np.array([float_down(r.const, "a constant of the property") for r in rows])
        self.const_near = np.array([float(r.const) for r in rows])
        self.delta_up = np.array(
            [[float_up(abs(a - Fraction(f)), "a coefficient") for a, f in zip(r.coeffs, fa)] for r, fa in zip(rows, A)]
        ).reshape(self.K, self.m)
        with faithful_sx():
            x = ca.SX.sym("x", self.n)
            y = ca.reshape(fn(x), self.m, 1)
            G = [_combination(self.A[k], y) for k in range(self.K)]
            self.rows_fn = ca.Function("G", [x], [ca.vertcat(*G) if G else ca.SX(0, 1)])
            self.F = IntervalFunction(ca.Function("Gy", [x], [ca.vertcat(*G, y)]), affine=True)
            J = ca.jacobian(ca.vertcat(*G), x) if G else ca.SX(0, self.n)
            self.jac_fn = ca.Function("J", [x], [J])
            self.D = IntervalFunction(ca.Function("dG", [x], [ca.vertcat(*G, ca.vec(J))]), affine=True)
        self._maps: dict[tuple[int, int], Any] = {}

    def lower(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """On the boxes ``[lo, hi]`` (``(B, n)``): the rows' lower bounds ``(K, B)``, whether
        each is valid (every entry it reads defined, ``(K, B)``), and each row's affine
        coefficients in units of the boxes' half-widths, ``|Z|`` of shape ``(K, n, B)`` (the
        linear part of the row's variation along each axis, for choosing where to split)."""
        plain, aff = self.F(lo.T, hi.T, affine=False), self.F(lo.T, hi.T, affine=True)
        K = self.K
        out_lo = np.maximum(plain.lo[0], aff.lo[0])
        out_hi = np.minimum(plain.hi[0], aff.hi[0])
        defined = plain.defined[0] & aff.defined[0]
        g_lo, ok = out_lo[:K], defined[:K].copy()
        assert aff.forms is not None  # an affine pass returns the forms
        Z = np.abs(aff.forms[0][0][:K, 1 : 1 + self.n, :])
        if self.mean_value and K:
            mv, smear = self._mean_value_lower(lo, hi)
            g_lo = np.maximum(g_lo, mv)
            Z = np.where(np.isfinite(mv)[:, None, :], smear, Z)
        mag = np.maximum(np.abs(out_lo[K:]), np.abs(out_hi[K:]))  # (m, B)
        L = round_down_sum(g_lo + self.const_down[:, None])
        for k in np.flatnonzero(self.delta_up.max(axis=1, initial=0.0) > 0):
            used = self.delta_up[k] > 0
            corr = np.zeros(lo.shape[0])
            for j in np.flatnonzero(used):
                corr = round_up_sum(corr + round_up(self.delta_up[k, j] * mag[j]))
            L[k] = round_down_sum(L[k] - corr)
            ok[k] &= defined[K:][used].all(axis=0)
        return L, ok, np.where(np.isfinite(Z), Z, 0.0)

    def _mean_value_lower(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``G(c) + [dG](X) . (X - c)`` rounded outward, ``(K, B)``, and each axis' share of its
        width, ``mag([dG_j]) * (hi_j - lo_j)`` (Kearfott's smear, ``(K, n, B)``, a heuristic for
        where to split); the bound is ``-inf`` where ``G`` is not
        proved continuous on the box or its derivative or ``G(c)`` not defined (Lebourg's
        mean-value theorem: ``G(x) - G(c) = z . (x - c)`` for ``z`` in Clarke's generalised
        gradient at a point between, which the enclosure of CasADi's derivative holds: an
        undecided ``relu`` / ``fmax`` derivative is enclosed by ``[0, 1]``)."""
        B, n, K = lo.shape[0], self.n, self.K
        c = lo + (hi - lo) / 2
        res = self.D(np.concatenate([lo, c]).T, np.concatenate([hi, c]).T)
        J_lo = res.lo[0][K:, :B].reshape(n, K, B)
        J_hi = res.hi[0][K:, :B].reshape(n, K, B)
        J_ok = res.defined[0][K:, :B].reshape(n, K, B).all(axis=0)
        valid = res.continuous[0][:K, :B] & J_ok & res.defined[0][:K, B:]
        dl, dh = i_sub(lo.T, hi.T, c.T, c.T)  # (n, B)
        out = np.empty((K, B))
        for k in range(K):
            sl, _ = i_dot(list(J_lo[:, k]), list(J_hi[:, k]), list(dl), list(dh))
            out[k] = round_down_sum(res.lo[0][k, B:] + sl)
        smear = np.maximum(np.abs(J_lo), np.abs(J_hi)).transpose(1, 0, 2) * (hi - lo).T[None]
        return np.where(valid, out, -np.inf), np.where(np.isfinite(smear), smear, 0.0)

    def values(self, X: np.ndarray) -> np.ndarray:
        """The rows' float64 values (nearest coefficients) at the points ``X`` ``(N, n)``:
        ``(K, N)``, for the search of counterexamples only (never for a proof)."""
        G = np.asarray(self._map(self.rows_fn, len(X))(X.T), dtype=float).reshape(self.K, len(X))
        return G + self.const_near[:, None]

    def jacobians(self, X: np.ndarray) -> np.ndarray:
        """``dG_k/dx`` at the points ``X``: ``(N, K, n)``."""
        J = np.asarray(self._map(self.jac_fn, len(X))(X.T), dtype=float)
        if not self.K:
            return np.zeros((len(X), 0, self.n))
        return J.reshape(self.K, self.n, len(X), order="F").transpose(2, 0, 1)

    def _map(self, fn: Any, N: int) -> Any:
        key = (id(fn), N)
        if key not in self._maps:
            self._maps[key] = fn.map(N)
        return self._maps[key]


def _combination(a: np.ndarray, y: Any) -> Any:
    """``sum_j a_j y_j`` over the nonzero ``a_j`` (a coefficient 1 or -1 written without a product)."""
    terms = []
    for j in np.flatnonzero(a):
        c = float(a[j])
        terms.append(y[j] if c == 1.0 else -y[j] if c == -1.0 else c * y[j])
    if not terms:
        return ca.SX(0.0)
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out
