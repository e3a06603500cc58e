"""Lower bounds of a convex ``V`` on a box from its tangent planes, rounded outward.

For a convex, differentiable ``V`` and any point ``p``, the tangent plane ``L_p(x) = V(p) +
gradV(p) . (x - p)`` lies below ``V`` everywhere (the supporting hyperplane). So for planes at
``p_1, ..., p_K`` and weights ``w_k >= 0`` with ``sum w_k = 1``,

    V(x) >= max_k L_k(x) >= sum_k w_k L_k(x)        for every x,

and the minimum of the right-hand side over a box ``[lo, hi]`` is separable: it is
``sum_k w_k V(p_k)`` plus, per axis ``i``, the smaller of the linear function
``sum_k w_k g_ki (x_i - p_ki)`` at ``x_i = lo_i`` and ``x_i = hi_i``. By linear-programming
duality the best weights give exactly ``min_box max_k L_k`` (Kelley's cutting-plane bound).

With one plane at the box's centre this is the mean-value form with the gradient's enclosure
over the box replaced by its value at one point. A strongly curved ``V`` (an ill-conditioned
quadratic, WSAQF's valleys) needs the second plane: at the vertex that minimises the first one,
where ``V`` is large, the two planes meet above the box's minimum. On an 8-D WSAQF box where
``V`` ranges over ``[0.21, 0.98]``, the plane at the centre gives ``-0.50`` and the pair
``0.18``.

**Rounding.** ``V(p_k)`` and ``gradV(p_k)`` are intervals (the outward-rounded evaluator on the
degenerate box ``[p_k, p_k]``); each product and sum is rounded outward (:mod:`lyapcert.verify.
interval`); a weight ``w`` is a multiple of ``2^-20`` in ``[0, 1]``, so ``1 - w`` is exact and
the weights sum to 1. For a fixed weight and a fixed gradient inside its interval, the per-axis
function is linear in ``x_i``, so its minimum over ``[lo_i, hi_i]`` is at an end; the interval
evaluation at both ends encloses it for every gradient in the interval. Every weight tried
gives a valid bound; the weights are only chosen by a heuristic (the breakpoints of the
piecewise-linear dual function, where the bound's maximum lies).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..interval import i_add, i_sub, round_down_sum
from ..interval.ops import i_mul
from ..interval.rounding import round_down, round_up

#: Weights are rounded to multiples of this, so that ``1 - w`` is exact.
WEIGHT_QUANTUM = 2.0**-20


@dataclasses.dataclass(frozen=True)
class Plane:
    """A tangent plane of ``V`` at the points ``p`` ``(B, n)``, one per box: ``V(p) >= v_lo``
    and ``g_lo <= gradV(p) <= g_hi`` ``(n, B)``."""

    p: np.ndarray
    v_lo: np.ndarray
    g_lo: np.ndarray
    g_hi: np.ndarray

    def minimising_vertex(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The vertex of each box where the plane is smallest (by the gradient's midpoint)."""
        g = 0.5 * (self.g_lo + self.g_hi)
        return np.where(g.T > 0, lo, hi)


def axis_terms(plane: Plane, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
    """The interval ``g_i (x_i - p_i)`` at ``x_i = lo_i`` and at ``x_i = hi_i``: ``(lo, hi)`` of
    each, shape ``(B, n)``."""
    gl, gh = plane.g_lo.T, plane.g_hi.T
    at_lo = i_mul(gl, gh, *i_sub(lo, lo, plane.p, plane.p))
    at_hi = i_mul(gl, gh, *i_sub(hi, hi, plane.p, plane.p))
    return (*at_lo, *at_hi)


def _scaled(w: np.ndarray, a_lo: np.ndarray, a_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``w [a]`` for ``w >= 0`` (broadcast), rounded outward."""
    lo, hi = w * a_lo, w * a_hi
    return round_down(lo), round_up(hi)


def two_plane_lower(first: Plane, second: Plane, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``max_w min_{x in box} (w L_1(x) + (1 - w) L_2(x))`` over the candidate weights (module
    docstring), a lower bound of a convex ``V`` on each box ``(B,)``: ``-inf`` where a plane's
    value is not finite."""
    with np.errstate(over="ignore", invalid="ignore"):  # an overflowing bound is not finite: dropped below
        return _two_plane_lower(first, second, lo, hi)


def _two_plane_lower(first: Plane, second: Plane, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    B, n = lo.shape
    t1, t2 = axis_terms(first, lo, hi), axis_terms(second, lo, hi)
    g1 = 0.5 * (first.g_lo + first.g_hi).T
    g2 = 0.5 * (second.g_lo + second.g_hi).T
    with np.errstate(divide="ignore", invalid="ignore"):
        brk = g2 / (g2 - g1)  # where axis i's slope w g1 + (1 - w) g2 changes sign
    cand = np.concatenate([np.zeros((B, 1)), np.ones((B, 1)), np.where((brk > 0) & (brk < 1), brk, 0.0)], axis=1)
    cand = np.round(cand / WEIGHT_QUANTUM) * WEIGHT_QUANTUM
    best = np.full(B, -np.inf)
    for k in range(cand.shape[1]):
        w = cand[:, k]
        u = 1.0 - w  # exact: w is a multiple of 2^-20 in [0, 1]
        ends = []
        for j in (0, 2):  # x_i = lo_i, then x_i = hi_i
            a = _scaled(w[:, None], t1[j], t1[j + 1])
            b = _scaled(u[:, None], t2[j], t2[j + 1])
            ends.append(i_add(*a, *b)[0])
        axis_min = np.minimum(ends[0], ends[1])
        total = np.zeros(B)
        for i in range(n):
            total = round_down_sum(total + axis_min[:, i])
        base = round_down_sum(_scaled(w, first.v_lo, first.v_lo)[0] + _scaled(u, second.v_lo, second.v_lo)[0])
        bound = round_down_sum(base + total)
        best = np.fmax(best, np.where(np.isfinite(bound), bound, -np.inf))
    return best
